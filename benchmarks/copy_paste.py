"""What copy-paste synthesis buys on a real table: a few labelled photos alone against the same
photos plus pasted tables made from them, with and without each ingredient.

    python benchmarks/copy_paste.py --source DIR_OF_SPLITS --work DIR [--photos 40]
        [--subset-seed 2101] [--paste-images 120] [--paste-seed 1] [--minutes 8]
        [--arms real paste no_strangers no_photometric] [--strangers KIND ...]

``--source`` holds ``train``, ``val`` and ``test`` dataset folders (``sorter-dataset import``
of a labelled set). ``--photos`` of train, drawn with ``--subset-seed``, are the engineer's
photos; the paste sets are made from them alone (backgrounds: the same photos with their parts
inpainted away). Every arm fine-tunes the shipped model through ``sorter-train``'s own module
(``--init``, ``--minutes``, ``--val`` on val: best.pt is chosen there), then scores best.pt on
test through ``sorter-detect`` and ``sorter-eval`` (AP50). An arm whose run folder already
holds a summary.json is scored, not retrained. Writes ``results.md`` and ``results.json``
into ``--work``, with the iterations each run reached and the load average around it.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from sorter_gui import shipped
from sorter_gui.fileio import atomic_write_json, atomic_write_text
from sorter_gui.sim.paste_clutter import StrangerClutter, clutter_kinds
from sorter_gui.vision.copy_paste import CopyPasteOptions, write_paste_dataset
from sorter_gui.vision.dataset import ANNOTATIONS_FILE, CocoDataset
from sorter_gui.vision.diffddet.validate import EVAL_SCORE_THRESHOLD

#: arm → the paste set it adds to the photos (None: the photos alone)
ARMS: dict[str, str | None] = {
    "real": None,
    "paste": "paste_full",
    "no_strangers": "paste_no_strangers",
    "no_photometric": "paste_no_photometric",
}
ARM_TITLES = {
    "real": "photos alone",
    "paste": "photos + paste (strangers, photometric)",
    "no_strangers": "photos + paste without strangers",
    "no_photometric": "photos + paste without photometric variation",
}


def subset(train: Path, out: Path, photos: int, seed: int) -> CocoDataset:
    """``photos`` images of ``train`` drawn with ``seed`` (kept if already written)."""
    if (out / ANNOTATIONS_FILE).is_file():
        found = CocoDataset.load(out)
        if (found.info.get("subset_seed"), len(found.images)) == (seed, photos):
            return found
    full = CocoDataset.load(train)
    if photos > len(full.images):
        raise SystemExit(f"--photos {photos}: {train} has only {len(full.images)} images")
    rng = np.random.default_rng(seed)
    chosen = sorted(rng.choice(len(full.images), photos, replace=False).tolist())
    part = full.select([full.images[i] for i in chosen])
    part.info = {**part.info, "subset_of": str(train), "subset_seed": seed}
    part.save(out)
    return part


def paste_set(name: str, photos: CocoDataset, out: Path, args: argparse.Namespace) -> Path:
    if (out / ANNOTATIONS_FILE).is_file():
        return out
    options = CopyPasteOptions()
    clutter = None
    if name != "paste_no_strangers":
        clutter = StrangerClutter(clutter_kinds(args.strangers, photos.categories))
    if name == "paste_no_photometric":
        options = CopyPasteOptions(photometric=None)
    started = time.perf_counter()
    made = write_paste_dataset(
        photos, out, args.paste_images, args.paste_seed, options=options, clutter=clutter,
        clutter_name="none" if clutter is None else "strangers " + " ".join(clutter.kinds),
    )  # fmt: skip
    print(
        f"{name}: {len(made.images)} images, {len(made.annotations)} parts in "
        f"{time.perf_counter() - started:.0f} s (load {os.getloadavg()[0]:.1f})",
        flush=True,
    )
    return out


def python_m(module: str, *argv: str) -> None:
    command = [sys.executable, "-m", module, *argv]
    done = subprocess.run(command, check=False)
    if done.returncode != 0:
        raise SystemExit(f"{' '.join(command)} failed with exit status {done.returncode}")


def train(run: Path, data: list[Path], val: Path, args: argparse.Namespace) -> dict[str, Any]:
    if not (run / "summary.json").is_file():
        argv = [a for d in data for a in ("--data", str(d))]
        argv += ["--val", str(val), "--init", str(args.init), "--minutes", f"{args.minutes:g}"]
        python_m("sorter_gui.vision.diffddet.train_cli", *argv, "--out", str(run), "--no-progress")
    return json.loads((run / "summary.json").read_text())


def score(run: Path, test: Path) -> dict[str, Any]:
    predictions, metrics = run / "test_predictions.json", run / "test_metrics.json"
    python_m(
        "sorter_gui.vision.detect_cli", str(test), "--model", str(run / "best.pt"),
        "--score-threshold", str(EVAL_SCORE_THRESHOLD), "--json", str(predictions),
    )  # fmt: skip
    python_m(
        "sorter_gui.vision.eval_cli", "--data", str(test), "--predictions", str(predictions),
        "--json", str(metrics),
    )  # fmt: skip
    return json.loads(metrics.read_text())


def table(rows: list[dict[str, Any]], parts: tuple[str, ...]) -> str:
    head = ["training data", "images", "iterations", "minutes", "load (1 min, start/end)"]
    head += [f"AP50 {p} %" for p in parts] + ["mAP50 %", "val score of best.pt"]
    lines = ["| " + " | ".join(head) + " |", "|---|" + "---:|" * (len(head) - 1)]
    for r in rows:
        m = r["metrics"]
        cells = [ARM_TITLES[r["arm"]], r["images"], r["iterations"], f"{r['minutes']:.1f}"]
        cells.append(f"{r['load_start']:.1f} / {r['load_end']:.1f}")
        cells += [f"{100 * m['per_class'][p]['ap50']:.1f}" for p in parts]
        cells += [f"{100 * m['category']['map50']:.1f}", f"{r['best_val']:.3f}"]
        lines.append("| " + " | ".join(str(c) for c in cells) + " |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--source", type=Path, required=True, help="folder with train, val, test")
    ap.add_argument("--work", type=Path, required=True, help="data and run folders")
    ap.add_argument("--photos", type=int, default=40, help="photos drawn from train (40)")
    ap.add_argument("--subset-seed", type=int, default=2101, help="their draw (2101)")
    ap.add_argument("--paste-images", type=int, default=120, help="images per paste set (120)")
    ap.add_argument("--paste-seed", type=int, default=1, help="paste sets' seed (1)")
    ap.add_argument("--minutes", type=float, default=8.0, help="budget of each run (8)")
    ap.add_argument("--init", type=Path, default=shipped.model_file(), help="model to tune")
    ap.add_argument("--arms", nargs="+", choices=tuple(ARMS), default=tuple(ARMS))
    ap.add_argument(
        "--strangers",
        nargs="+",
        default=None,
        help="stranger kinds as clutter (default: those not named like a part)",
    )
    args = ap.parse_args(argv)
    for split in ("train", "val", "test"):
        if not (args.source / split / ANNOTATIONS_FILE).is_file():
            print(f"copy_paste: {args.source / split} holds no dataset", file=sys.stderr)
            return 2
    photos_dir = args.work / f"train{args.photos}"
    photos = subset(args.source / "train", photos_dir, args.photos, args.subset_seed)
    rows = []
    for arm in args.arms:
        data = [photos_dir]
        name = ARMS[arm]
        if name is not None:
            data.append(paste_set(name, photos, args.work / name, args))
        run = args.work / "runs" / arm
        load_start = os.getloadavg()[0]
        summary = train(run, data, args.source / "val", args)
        load_end = os.getloadavg()[0]
        metrics = score(run, args.source / "test")
        rows.append(
            {
                "arm": arm,
                "data": [str(d) for d in data],
                "images": sum(len(CocoDataset.load(d, check_files=False).images) for d in data),
                "iterations": summary["iterations"],
                "minutes": summary["elapsed_s"] / 60.0,
                "best_val": summary["best"],
                "load_start": load_start,
                "load_end": load_end,
                "metrics": metrics,
            }
        )
        print(table(rows, photos.categories), flush=True)
    text = (
        f"{args.photos} photos of {args.source / 'train'} (seed {args.subset_seed}), paste sets of"
        f" {args.paste_images} images (seed {args.paste_seed}); fine-tuned from {args.init} for"
        f" {args.minutes:g} min each, best.pt chosen on {args.source / 'val'}, scored on"
        f" {args.source / 'test'} (score >= {EVAL_SCORE_THRESHOLD}, 1 DDIM step).\n\n"
        + table(rows, photos.categories)
        + "\n"
    )
    atomic_write_text(args.work / "results.md", text)
    settings = {k: str(v) for k, v in vars(args).items()}
    atomic_write_json(args.work / "results.json", {"rows": rows, "args": settings}, indent=2)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
