"""``sorter-dataset``: generate, check, look at, import and export datasets.

sorter-dataset synth --images 200 --seed 1 --out data/synth [--width 1280 --height 1024]
sorter-dataset check data/synth
sorter-dataset show data/synth --out sheet.png
sorter-dataset import SOURCE --out DIR [--format auto|yolo|yolo-obb|dota|labelme|coco|...]
                     [--names A B ...] [--images FOLDER] [--force]
sorter-dataset export DIR --format yolo-obb|yolo|dota|coco --out OUT [--force]
sorter-dataset paste DIR --out OUT --images N [--seed S] [--backgrounds FOLDER]
                     [--no-strangers | --strangers KIND ...] [--no-photometric] [--force]
"""

from __future__ import annotations

import argparse
import sys
import time
from collections import Counter
from collections.abc import Callable, Sequence
from pathlib import Path

from sorter_gui import cli_common, plugins
from sorter_gui.cli_common import default_workers, integer
from sorter_gui.vision.copy_paste import CopyPasteOptions, write_paste_dataset
from sorter_gui.vision.dataset import ANNOTATIONS_FILE, IMAGE_FORMATS, CocoDataset, DatasetError
from sorter_gui.vision.detection import NUM_DIRECTIONS
from sorter_gui.vision.draw import save_contact_sheet
from sorter_gui.vision.formats.convert import (
    EXPORT_FORMATS,
    IMPORT_FORMATS,
    export_labels,
    import_labels,
    load_datasets,
)
from sorter_gui.vision.formats.labels import LabelError, split_names

PROG = "sorter-dataset"
EXAMPLES = """examples:
  sorter-dataset synth --images 200 --seed 1 --out data/synth [--width 1280 --height 1024]
  sorter-dataset check data/synth
  sorter-dataset show data/synth --out sheet.png
  sorter-dataset paste my_photos --out data/pasted --images 200 --seed 1"""
MAX_SIDE = 8192  # pixels of a rendered image


def build_parser() -> argparse.ArgumentParser:
    parser = cli_common.make_parser(PROG, "Generate, check and look at datasets.", epilog=EXAMPLES)
    sub = cli_common.add_subcommands(parser)

    synth = sub.add_parser("synth", help="render a synthetic dataset with exact labels")
    synth.add_argument(
        "--images", type=integer(1, 1_000_000), required=True, help="number of images"
    )
    synth.add_argument(
        "--seed", type=integer(0, 2**32 - 1), default=0, help="dataset seed (default 0)"
    )
    synth.add_argument("--out", type=Path, required=True, help="output folder")
    synth.add_argument(
        "--width", type=integer(32, MAX_SIDE), default=1280, help="image width (default 1280)"
    )
    synth.add_argument(
        "--height", type=integer(32, MAX_SIDE), default=1024, help="image height (default 1024)"
    )
    synth.add_argument(
        "--angles",
        choices=("any", "paper"),
        default="any",
        help="any: parts at any angle (default); paper: near the four direction classes",
    )
    synth.add_argument(
        "--parts",
        nargs="+",
        default=None,
        metavar="NAME",
        help="the dataset's parts, any the renderer draws (default: stabilivolt drcode "
        "inductance; see the error for the list)",
    )
    synth.add_argument(
        "--distractors",
        nargs="+",
        default=(),
        metavar="NAME",
        help="other renderable parts drawn unlabelled among them (0 to 3 per image)",
    )
    synth.add_argument(
        "--table",
        choices=("apart", "hostile"),
        default="apart",
        help="apart: parts apart on plain mats (default); hostile: the hostile table's generator "
        "(touching parts and heaps, unlabelled strangers, printed sheets, light casts, glints)",
    )
    synth.add_argument(
        "--parts-per-image",
        type=integer(1, 200),
        nargs=2,
        default=None,
        metavar=("MIN", "MAX"),
        help="parts drawn per image (default 4 14)",
    )
    synth.add_argument("--format", choices=IMAGE_FORMATS, default="png", help="image files")
    synth.add_argument(
        "--workers",
        type=integer(1, 256),
        default=None,
        help=f"processes (default {default_workers()})",
    )
    synth.add_argument("--force", action="store_true", help="replace a dataset already in --out")

    check = sub.add_parser(
        "check", help="validate a dataset folder (or a folder of splits), decoding every image"
    )
    check.add_argument("directory", type=Path, help="the dataset folder")

    show = sub.add_parser("show", help="draw a contact sheet of labelled images")
    show.add_argument("directory", type=Path, help="the dataset folder")
    show.add_argument("--out", type=Path, required=True, help="image file to write (.png/.jpg)")
    show.add_argument(
        "--max-images", type=integer(1, 10_000), default=16, help="images shown (default 16)"
    )
    show.add_argument(
        "--columns", type=integer(1, 100), default=4, help="images per row (default 4)"
    )
    show.add_argument(
        "--tile-width",
        type=integer(16, 4096),
        default=400,
        help="width of each image in the sheet, pixels (default 400)",
    )

    imp = sub.add_parser(
        "import",
        help="turn label files from YOLO, DOTA, labelme, COCO (CVAT), Label Studio into datasets",
    )
    imp.add_argument("source", type=Path, help="data.yaml, a JSON file or a folder of labels")
    imp.add_argument("--out", type=Path, required=True, help="folder to write (one per split)")
    imp.add_argument(
        "--format",
        choices=("auto", *IMPORT_FORMATS),
        default="auto",
        help="the labelling tool's format (default auto: recognised from the files)",
    )
    imp.add_argument(
        "--names",
        nargs="+",
        default=None,
        help="part names in class-index order (YOLO without names) or the catalogue to keep",
    )
    imp.add_argument(
        "--images",
        type=Path,
        action="append",
        default=[],
        help="another folder to look for images in (COCO, labelme, Label Studio)",
    )
    imp.add_argument("--force", action="store_true", help="replace a non-empty --out")

    exp = sub.add_parser("export", help="write a dataset as YOLO-OBB, YOLO, DOTA or COCO")
    exp.add_argument("directory", type=Path, help="a dataset folder or a folder of splits")
    exp.add_argument("--format", choices=EXPORT_FORMATS, required=True, help="format to write")
    exp.add_argument("--out", type=Path, required=True, help="folder to write")
    exp.add_argument("--force", action="store_true", help="replace a non-empty --out")

    paste = sub.add_parser(
        "paste",
        help="copy-paste synthesis: more labelled tables from a few labelled photos",
    )
    paste.add_argument("directory", type=Path, help="the labelled photos (a dataset folder)")
    paste.add_argument("--out", type=Path, required=True, help="output folder")
    paste.add_argument(
        "--images", type=integer(1, 1_000_000), required=True, help="number of images"
    )
    paste.add_argument(
        "--seed", type=integer(0, 2**32 - 1), default=0, help="dataset seed (default 0)"
    )
    paste.add_argument(
        "--backgrounds",
        type=Path,
        default=None,
        help="folder of empty-table photos (default: the photos with their parts removed)",
    )
    clutter = paste.add_mutually_exclusive_group()
    clutter.add_argument(
        "--no-strangers", action="store_true", help="no rendered strangers as clutter"
    )
    clutter.add_argument(
        "--strangers",
        nargs="+",
        default=None,
        metavar="KIND",
        help="the stranger kinds drawn as clutter (default: every kind not named like a part;"
        " leave out those that look like one of your parts, e.g. screw beside bolts)",
    )
    paste.add_argument(
        "--no-photometric",
        action="store_true",
        help="no exposure, white balance, blur, noise or JPEG variation (images as PNG)",
    )
    paste.add_argument("--force", action="store_true", help="replace a dataset already in --out")
    return parser


def cmd_synth(args: argparse.Namespace) -> int:
    cli_common.output_dir(args.out, "--out")
    if (args.out / ANNOTATIONS_FILE).exists() and not args.force:
        return fail(f"{args.out} already holds a dataset (pass --force to replace it)")
    if args.width < 32 or args.height < 32:
        return fail(f"image size must be at least 32x32 (got {args.width}x{args.height})")
    if args.parts_per_image is not None and args.parts_per_image[0] > args.parts_per_image[1]:
        low, high = args.parts_per_image
        return fail(f"--parts-per-image: expected MIN <= MAX, got {low} {high}")
    # the simulator's renderer, installed as the dataset renderer "synth"
    write_synth_dataset = plugins.load(plugins.DATASET_RENDERER, "synth")
    started = time.perf_counter()
    dataset = write_synth_dataset(
        args.out,
        args.images,
        args.seed,
        args.width,
        args.height,
        image_format=args.format,
        workers=args.workers,
        progress=_progress_printer(args.images),
        angles=args.angles,
        table=args.table,
        **({} if args.parts_per_image is None else {"parts": tuple(args.parts_per_image)}),
        **({} if args.parts is None else {"catalogue": tuple(args.parts)}),
        **({"distractors": tuple(args.distractors)} if args.distractors else {}),
    )
    elapsed = time.perf_counter() - started
    print(
        f"wrote {len(dataset.images)} images, {len(dataset.annotations)} parts to {args.out} "
        f"in {elapsed:.1f} s ({len(dataset.images) / elapsed:.1f} images/s)"
    )
    return 0


def cmd_paste(args: argparse.Namespace) -> int:
    cli_common.output_dir(args.out, "--out")
    clutter = None
    if not args.no_strangers:
        # the simulator's strangers, installed as the dataset renderer "strangers"
        make_clutter = plugins.load(plugins.DATASET_RENDERER, "strangers")
        parts = CocoDataset.load(args.directory, check_files=False).categories
        clutter = make_clutter(args.strangers, parts)
    options = CopyPasteOptions(photometric=None) if args.no_photometric else CopyPasteOptions()
    started = time.perf_counter()
    dataset = write_paste_dataset(
        args.directory,
        args.out,
        args.images,
        args.seed,
        backgrounds=args.backgrounds,
        options=options,
        clutter=clutter,
        clutter_name="" if clutter is None else f"strangers {' '.join(clutter.kinds)}",
        force=args.force,
        progress=_progress_printer(args.images),
    )
    elapsed = time.perf_counter() - started
    info = dataset.info
    print(
        f"wrote {len(dataset.images)} images, {len(dataset.annotations)} parts to {args.out} in"
        f" {elapsed:.1f} s, from {info['cutouts']} cut-outs (masks {info['cutout_masks']},"
        f" {info['parts_left_out']} parts left out) on {info['background_count']} backgrounds"
        f" ({info['backgrounds']}); clutter: {info['clutter']}"
    )
    return 0


def _progress_printer(total: int) -> Callable[[int, int], None]:
    """Report progress on stderr about every tenth of the way (for long runs)."""
    step = max(1, total // 10)

    def report(done: int, total: int) -> None:
        if total >= 20 and (done % step == 0 or done == total):
            print(f"  {done}/{total} images", file=sys.stderr, flush=True)

    return report


def cmd_check(args: argparse.Namespace) -> int:
    folders = [args.directory]
    if not (args.directory / ANNOTATIONS_FILE).is_file() and args.directory.is_dir():
        splits = sorted(p for p in args.directory.iterdir() if (p / ANNOTATIONS_FILE).is_file())
        folders = splits or folders
    problems: list[str] = []
    summaries = []
    for folder in folders:
        dataset = CocoDataset.load(folder, validate=False)
        found = dataset.problems(source=str(folder / ANNOTATIONS_FILE))
        if not any("is missing" in p for p in found):
            found += dataset.check_image_files()
        problems += found
        summaries.append(summary(dataset, folder))
    if problems:
        for problem in problems:
            print(problem, file=sys.stderr)
        print(f"{args.directory}: {len(problems)} problems", file=sys.stderr)
        return 1
    print("\n".join(summaries))
    return 0


def summary(dataset: CocoDataset, where: Path) -> str:
    per_cat = Counter(a.category for a in dataset.annotations)
    per_dir = Counter(a.direction for a in dataset.annotations)
    sizes = Counter((e.width, e.height) for e in dataset.images)
    oriented = sum(a.rbox is not None for a in dataset.annotations)
    directions = ", ".join(f"{d}: {per_dir[d]}" for d in range(NUM_DIRECTIONS))
    if per_dir[None]:
        directions += f", unknown: {per_dir[None]}"
    lines = [
        f"{where}: OK, {len(dataset.images)} images, {len(dataset.annotations)} parts",
        "  sizes: " + ", ".join(f"{w}x{h} ({n})" for (w, h), n in sorted(sizes.items())),
        "  categories: " + ", ".join(f"{n} {per_cat[i]}" for i, n in enumerate(dataset.categories)),
        "  directions: " + directions,
    ]
    if oriented:
        lines.append(f"  oriented boxes: {oriented}")
    return "\n".join(lines)


def cmd_show(args: argparse.Namespace) -> int:
    if args.out.suffix.lower() not in (".png", ".jpg", ".jpeg"):
        return fail(f"{args.out}: the contact sheet must be a .png or .jpg file")
    cli_common.output_file(args.out, "--out")
    dataset = CocoDataset.load(args.directory)
    if not dataset.images:
        return fail(f"{args.directory}: the dataset has no images")
    save_contact_sheet(
        dataset,
        args.out,
        columns=args.columns,
        tile_width=args.tile_width,
        max_images=args.max_images,
    )
    shown = min(args.max_images, len(dataset.images))
    print(f"wrote {args.out} ({shown} of {len(dataset.images)} images)")
    return 0


def cmd_import(args: argparse.Namespace) -> int:
    report = import_labels(
        args.source,
        args.out,
        fmt=args.format,
        names=split_names(args.names),
        image_dirs=args.images,
        force=args.force,
    )
    for note in report.notes:
        print(f"note: {note}", file=sys.stderr)
    first = next(iter(report.datasets.values()))
    print(
        f"imported {args.source} ({report.format}) into {args.out}; parts:"
        f" {', '.join(first.categories)}"
    )
    for split, dataset in report.datasets.items():
        anns = dataset.annotations
        oriented = sum(a.direction is not None for a in anns)
        print(
            f"  {split or '.'}: {len(dataset.images)} images, {len(anns)} parts"
            f" ({oriented} with a direction)"
        )
    return 0


def cmd_export(args: argparse.Namespace) -> int:
    notes = export_labels(args.directory, args.format, args.out, force=args.force)
    for note in notes:
        print(f"note: {note}", file=sys.stderr)
    datasets = load_datasets(args.directory)
    images = sum(len(d.images) for d in datasets.values())
    parts = sum(len(d.annotations) for d in datasets.values())
    print(f"exported {images} images, {parts} parts as {args.format} to {args.out}")
    return 0


def fail(message: str) -> int:
    return cli_common.fail(PROG, message)


def fail_all(exc: LabelError) -> int:
    """Every problem on its own line, then the one-line summary."""
    for problem in exc.problems:
        print(problem, file=sys.stderr)
    count = len(exc.problems)
    noun = "problem" if count == 1 else "problems"
    print(f"sorter-dataset: error: {count} {noun}; nothing written", file=sys.stderr)
    return 2


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    commands = {
        "synth": cmd_synth,
        "check": cmd_check,
        "show": cmd_show,
        "import": cmd_import,
        "export": cmd_export,
        "paste": cmd_paste,
    }
    try:
        cli_common.start_logging(args, PROG)
        return commands[args.command](args)
    except LabelError as exc:
        return fail_all(exc)
    except cli_common.UsageError as exc:
        return fail(str(exc))
    except DatasetError as exc:
        return fail(str(exc).replace("\n", "; "))
    except (OSError, ValueError, plugins.UnknownBackendError) as exc:
        return fail(str(exc))
    except KeyboardInterrupt:
        return fail("interrupted")


if __name__ == "__main__":
    sys.exit(main())
