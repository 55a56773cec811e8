"""Taught from a few real photos: fine-tune the shipped model on 10, 40 and 400 real photos of a
labelled set (a YOLO ``data.yaml``, by default the nuts-bolts table photos), choose on its valid
split, score on its test split.

Each run goes through the product's own code: the importer (``sorter-dataset import``) reads the
data.yaml into a work folder (the photos are never copied into the repository), a seeded subset
of its train split is the training data, ``sorter-train --init MODEL --minutes M --val VALID``
trains (choosing best.pt and its operating point on VALID only), and the detector loaded from
best.pt is scored on TEST: AP50 and AP50:95 on every part, and at the model's own operating
point recall, precision, the share of test photos with every part found and with no false
detection. ``--data`` mixes extra training sets in (e.g. synthesised ones).

Prints a markdown table, with the iterations per minute and the load average (the machine may
be shared):

    python benchmarks/teach_real.py [DATA_YAML] [--photos 10 40 400] [--minutes 20]
        [--data EXTRA_DIR ...] [--config TRAIN_TOML] [--work DIR] [--seed 0] [--json OUT]
    python benchmarks/teach_real.py [DATA_YAML] --score MODEL.pt   (score one model on test)
"""

from __future__ import annotations

import argparse
import json
import os
import random
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import torch

from sorter_gui import shipped
from sorter_gui.config import save_toml
from sorter_gui.fileio import atomic_write_json
from sorter_gui.vision.dataset import ANNOTATIONS_FILE, CocoDataset
from sorter_gui.vision.diffddet import load_detector
from sorter_gui.vision.diffddet.checkpoint import operating_point_of, read_checkpoint
from sorter_gui.vision.diffddet.config import RunConfig, load_run_config
from sorter_gui.vision.diffddet.finetune import finetune_model_config
from sorter_gui.vision.diffddet.train_cli import main as train_main
from sorter_gui.vision.diffddet.validate import EVAL_SCORE_THRESHOLD
from sorter_gui.vision.evaluate import detect_dataset, evaluate_report
from sorter_gui.vision.formats.convert import import_labels
from sorter_gui.vision.operating_point import DEFAULT_THRESHOLD

DEFAULT_DATA = Path("/work/shared/data/nuts-bolts/data.yaml")
SPLITS = ("train", "val", "test")


def imported(data_yaml: Path, work: Path) -> dict[str, CocoDataset]:
    """The data.yaml's splits, imported with the product's importer into ``work/imported``
    (reused when a previous run imported the same file)."""
    folder = work / "imported"
    stamp = folder / "source.json"
    source = {"data": str(data_yaml.resolve()), "mtime": data_yaml.stat().st_mtime}
    if not (stamp.is_file() and json.loads(stamp.read_text()) == source):
        import_labels(data_yaml, folder, force=True)
        atomic_write_json(stamp, source)
    missing = [s for s in SPLITS if not (folder / s / ANNOTATIONS_FILE).is_file()]
    if missing:
        raise SystemExit(f"{data_yaml}: no {', '.join(missing)} split; expected train, val, test")
    return {s: CocoDataset.load(folder / s) for s in SPLITS}


def train_subset(train: CocoDataset, photos: int, seed: int, work: Path) -> Path:
    """A seeded ``photos``-image subset of the train split, written as its own dataset."""
    if photos > len(train.images):
        raise SystemExit(f"--photos {photos}: the train split has only {len(train.images)}")
    chosen = random.Random(seed).sample(sorted(train.images, key=lambda e: e.id), photos)
    folder = work / f"train_{photos}_seed{seed}"
    if not (folder / ANNOTATIONS_FILE).is_file():
        train.select(sorted(chosen, key=lambda e: e.id)).save(folder)
    return folder


def score(model: Path, test: CocoDataset) -> dict[str, Any]:
    """AP on ``test`` (detections down to the evaluation threshold, so AP sees the whole curve)
    and the figures at the model's own operating point."""
    point = operating_point_of(read_checkpoint(model), model)
    threshold = DEFAULT_THRESHOLD if point is None else point.threshold
    detector = load_detector(model, score_threshold=EVAL_SCORE_THRESHOLD)
    found, seconds = detect_dataset(detector, test)
    report = evaluate_report(test, found, score_threshold=threshold)
    m = report.metrics
    return {
        "ap50": m["category"]["map50"],
        "ap50_95": m["category"]["map50_95"],
        "ap50_per_part": {n: m["per_class"][n]["ap50"] for n in test.categories},
        "at_threshold": m["operating_point"],
        "operating_point": None if point is None else point.to_dict(),
        "ms_per_image": 1000.0 * sum(seconds) / max(len(seconds), 1),
    }


def input_config(init: Path, size: str, work: Path) -> Path:
    """The fine-tune's network (from ``init``) at another input size ``WxH``, with the shipped
    fine-tuning [train]: a sorter-train --config."""
    try:
        width, height = (int(v) for v in size.lower().split("x"))
    except ValueError:
        raise SystemExit(f"--input {size}: expected WIDTHxHEIGHT, e.g. 416x416") from None
    model = finetune_model_config(init).model_copy(
        update={"input_width": width, "input_height": height}
    )
    train = load_run_config(shipped.detector_config("finetune")).train
    return save_toml(work / f"input{width}x{height}.toml", RunConfig(model=model, train=train))


def fine_tune(
    train_dir: Path, extra: list[Path], val: Path, args: argparse.Namespace, out: Path
) -> dict[str, Any]:
    command = ["--data", str(train_dir)]
    for folder in extra:
        command += ["--data", str(folder)]
    command += ["--val", str(val), "--init", str(args.init), "--minutes", f"{args.minutes:g}"]
    command += ["--seed", str(args.seed), "--out", str(out), "--no-progress", "--device", "cpu"]
    if args.config is not None:
        command += ["--config", str(args.config)]
    load_before = os.getloadavg()
    started = time.perf_counter()
    code = train_main(command)
    if code != 0:
        raise SystemExit(f"sorter-train {' '.join(command)} failed with exit status {code}")
    summary = json.loads((out / "summary.json").read_text())
    summary["wall_s"] = time.perf_counter() - started
    summary["load_before"] = load_before
    summary["load_after"] = os.getloadavg()
    return summary


def pct(value: float | None) -> str:
    return "n/a" if value is None else f"{100.0 * value:.1f}"


def row_cells(row: dict[str, Any]) -> list[str]:
    s, t = row["score"], row["score"]["at_threshold"]
    summary = row.get("summary") or {}
    minutes = summary.get("elapsed_s", 0.0) / 60
    iterations = summary.get("iterations")
    rate = f"{iterations / minutes:.1f}" if minutes and iterations else "n/a"
    load = summary.get("load_after")
    return [
        row["label"],
        f"{minutes:.1f}" if summary else "n/a",
        "n/a" if iterations is None else str(iterations),
        rate,
        pct(s["ap50"]),
        pct(s["ap50_95"]),
        pct(t["recall"]),
        pct(t["precision"]),
        f"{t['threshold']:.3f}",
        pct(t["images_all_found"]),
        pct(t["images_no_false"]),
        "n/a" if load is None else f"{load[0]:.1f}",
    ]


HEAD = [
    "training photos",
    "minutes",
    "iterations",
    "it/min",
    "AP50 %",
    "AP50:95 %",
    "recall % at op.",
    "precision % at op.",
    "threshold (op.)",
    "test photos, every part found %",
    "test photos, no false detection %",
    "load (1 min)",
]


def table(rows: list[dict[str, Any]]) -> str:
    lines = ["| " + " | ".join(HEAD) + " |", "|---|" + "---:|" * (len(HEAD) - 1)]
    lines += ["| " + " | ".join(row_cells(r)) + " |" for r in rows]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("data_yaml", type=Path, nargs="?", default=DEFAULT_DATA, help="data.yaml")
    ap.add_argument("--photos", type=int, nargs="+", default=[10, 40, 400])
    ap.add_argument("--minutes", type=float, default=20.0, help="budget of each run (<= 20)")
    ap.add_argument("--data", type=Path, action="append", default=[], help="extra training set")
    ap.add_argument("--config", type=Path, default=None, help="sorter-train --config (TOML)")
    ap.add_argument(
        "--input", default=None, help="train and detect at this input size WxH (e.g. 384x384)"
    )
    ap.add_argument("--init", type=Path, default=shipped.model_file(), help="model to fine-tune")
    ap.add_argument("--work", type=Path, default=None, help="imported data and runs (tmp)")
    ap.add_argument("--seed", type=int, default=0, help="subset and training seed")
    ap.add_argument("--score", type=Path, default=None, help="only score this model on test")
    ap.add_argument("--json", type=Path, default=None, help="also write the figures here")
    args = ap.parse_args(argv)
    if not args.data_yaml.is_file():
        print(f"teach_real: {args.data_yaml}: no such data.yaml", file=sys.stderr)
        return 2
    if not 0 < args.minutes <= 20 or min(args.photos) < 1:
        print("teach_real: --minutes must be in (0, 20] and --photos positive", file=sys.stderr)
        return 2
    work = args.work or Path(tempfile.mkdtemp(prefix="sorter-teach-real-"))
    sets = imported(args.data_yaml, work)
    if args.input is not None:
        if args.config is not None:
            print("teach_real: give --config or --input, not both", file=sys.stderr)
            return 2
        args.config = input_config(args.init, args.input, work)
    rows: list[dict[str, Any]] = []
    if args.score is not None:
        rows.append({"label": str(args.score), "score": score(args.score, sets["test"])})
    for photos in [] if args.score is not None else args.photos:
        train_dir = train_subset(sets["train"], photos, args.seed, work)
        tag = "" if args.config is None else f"_{args.config.stem}"
        out = work / "runs" / f"photos{photos}_{args.minutes:g}min_seed{args.seed}{tag}"
        summary = fine_tune(train_dir, args.data, sets["val"].root, args, out)
        label = str(photos) + (f" + {len(args.data)} extra set(s)" if args.data else "")
        rows.append(
            {"label": label, "summary": summary, "score": score(out / "best.pt", sets["test"])}
        )
        print(table(rows[-1:]), flush=True)
    test, val = sets["test"], sets["val"]
    print(
        f"\n### Taught from real photos: {args.data_yaml}\n\n"
        f"parts {', '.join(test.categories)}; chosen on valid ({len(val.images)} photos, "
        f"{len(val.annotations)} parts), scored on test ({len(test.images)} photos, "
        f"{len(test.annotations)} parts); fine-tuned from {args.init} for at most "
        f"{args.minutes:g} CPU minutes (torch {torch.__version__}, {torch.get_num_threads()} "
        f"threads, {os.cpu_count()} cores); AP at score >= {EVAL_SCORE_THRESHOLD}, the rest at "
        "the model's own operating point (chosen on valid).\n"
    )
    print(table(rows))
    if args.json is not None:
        atomic_write_json(args.json, {"data": str(args.data_yaml), "rows": rows})
    return 0


if __name__ == "__main__":
    sys.exit(main())
