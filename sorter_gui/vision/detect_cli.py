"""``sorter-detect``: run a detector over an image or a folder and write COCO results.

    sorter-detect IMAGE|DIR --detector classic [--json OUT] [--draw OUT_DIR]
    sorter-detect IMAGE|DIR --model model.pt [--steps 4 --device cuda --score-threshold 0.5]

A model's detections are kept from its own operating point (the score threshold its training
chose on the validation split) unless ``--score-threshold`` overrides it.

When DIR holds an ``annotations.json``, its images are used and each result's ``image_id``
matches the dataset, so the JSON goes straight into ``sorter-eval``. Otherwise the image
files of DIR are taken in name order and numbered from 1.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import cv2

from sorter_gui import cli_common
from sorter_gui.cli_common import integer, probability
from sorter_gui.fileio import IMAGE_SUFFIXES, is_image_file
from sorter_gui.vision.classic import ClassicDetector
from sorter_gui.vision.dataset import ANNOTATIONS_FILE, CocoDataset, DatasetError, write_image
from sorter_gui.vision.detection import Detector
from sorter_gui.vision.draw import draw_detections
from sorter_gui.vision.results import detection_to_result, save_results

PROG = "sorter-detect"
EXAMPLES = """examples:
  sorter-detect IMAGE|DIR --detector classic [--json OUT] [--draw OUT_DIR]
  sorter-detect IMAGE|DIR --model model.pt [--steps 4 --device cuda --score-threshold 0.5]

When DIR holds an annotations.json, its images are used and each result's image_id matches
the dataset, so the JSON goes straight into sorter-eval. Otherwise the image files of DIR are
taken in name order and numbered from 1."""


class InputError(ValueError):
    """Bad command-line input (shown as one line)."""


def build_parser() -> argparse.ArgumentParser:
    parser = cli_common.make_parser(
        PROG,
        "Run a detector over an image or a folder and write COCO results.",
        epilog=EXAMPLES,
    )
    parser.add_argument("input", type=Path, help="an image file or a folder of images / dataset")
    parser.add_argument(
        "--detector", choices=("classic",), default=None, help="built-in detector (default)"
    )
    parser.add_argument("--model", type=Path, default=None, help="DiffDDet checkpoint")
    parser.add_argument(
        "--steps", type=integer(1, 10), default=1, help="DiffDDet sampling steps (1 to 10)"
    )
    parser.add_argument("--device", default="cpu", help="DiffDDet torch device")
    parser.add_argument(
        "--score-threshold",
        type=probability,
        default=None,
        help="drop lower scores (0 to 1; default: the model's operating point, 0.5 for a model "
        "that records none; the classical detector: 0)",
    )
    parser.add_argument("--json", type=Path, default=None, help="write COCO results here")
    parser.add_argument("--draw", type=Path, default=None, help="write overlay images here")
    return parser


def make_detector(args: argparse.Namespace) -> Detector:
    if args.model is not None and args.detector is not None:
        raise InputError("give either --detector or --model, not both")
    if args.steps < 1:
        raise InputError(f"--steps must be at least 1 (got {args.steps})")
    if args.score_threshold is not None and not 0.0 <= args.score_threshold <= 1.0:
        raise InputError(f"--score-threshold must be in [0, 1] (got {args.score_threshold})")
    if args.model is not None:
        if not args.model.is_file():
            raise InputError(f"{args.model}: model file not found")
        try:
            from sorter_gui.vision.diffddet import load_detector  # deferred: imports torch
        except ImportError as exc:
            raise InputError(f"the DiffDDet detector is not available: {exc}") from None
        try:
            return load_detector(
                args.model,
                device=args.device,
                steps=args.steps,
                score_threshold=args.score_threshold,
            )
        except (ValueError, OSError, RuntimeError) as exc:  # CheckpointError names the file
            message = str(exc)
            raise InputError(
                message if str(args.model) in message else f"{args.model}: {message}"
            ) from None
    threshold = 0.0 if args.score_threshold is None else args.score_threshold
    return ClassicDetector(score_threshold=threshold)


def list_inputs(path: Path) -> list[tuple[int, Path]]:
    """(image_id, file) for an image, a dataset folder or a plain folder of images."""
    if path.is_file():
        if not is_image_file(path):
            raise InputError(f"{path}: not an image file (expected one of {IMAGE_SUFFIXES})")
        return [(1, path)]
    if not path.is_dir():
        raise InputError(f"{path}: no such image file or folder")
    if (path / ANNOTATIONS_FILE).is_file():
        dataset = CocoDataset.load(path)
        return [(e.id, dataset.image_path(e)) for e in dataset.images]
    files = sorted(p for p in path.iterdir() if is_image_file(p))
    if not files:
        raise InputError(f"{path}: the folder holds no images")
    return list(enumerate(files, start=1))


def run(args: argparse.Namespace) -> int:
    if args.json is not None:
        cli_common.output_file(args.json, "--json")
    if args.draw is not None:
        cli_common.output_dir(args.draw, "--draw")
    inputs = list_inputs(args.input)
    detector = make_detector(args)
    results = []
    elapsed = 0.0
    for image_id, file in inputs:
        image = cv2.imread(str(file), cv2.IMREAD_COLOR)
        if image is None:
            raise InputError(f"{file}: cannot be read as an image")
        started = time.perf_counter()
        detections = detector.detect(image)
        elapsed += time.perf_counter() - started
        for d in detections:
            results.append(dict(detection_to_result(image_id, d), file_name=file.name))
        if args.json is None:
            print(f"{file.name} (image_id {image_id}): {len(detections)} parts")
            for d in detections:
                x0, y0, x1, y1 = d.box_xyxy
                angle = "" if d.angle_deg is None else f" angle {d.angle_deg:5.1f}"
                label = detector.catalogue.label(d.category, d.direction)
                print(
                    f"  {label:<13} score {d.score:.2f} box [{x0:.0f}, {y0:.0f}, {x1:.0f},"
                    f" {y1:.0f}]{angle}"
                )
        if args.draw is not None:
            drawn = draw_detections(image, detections, names=detector.part_names)
            write_image(args.draw / f"{file.stem}.png", drawn)
    if args.json is not None:
        save_results(args.json, results)
    describe = getattr(detector, "threshold_source", None)
    threshold = (
        f"; score threshold {detector.score_threshold:.3f}, {describe()}"
        if callable(describe)
        else ""
    )
    print(
        f"{detector.name}: {len(results)} detections in {len(inputs)} images, "
        f"{1000.0 * elapsed / len(inputs):.1f} ms per image"
        + ("" if args.json is None else f"; wrote {args.json}")
        + threshold
    )
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        cli_common.start_logging(args, PROG)
        return run(args)
    except (InputError, DatasetError, OSError, cli_common.UsageError) as exc:
        print(f"{PROG}: error: {str(exc).replace(chr(10), '; ')}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
