"""Few-shot fine-tuning: AP50 after N minutes of CPU training from the shipped model, against
training the same network from scratch for the same time.

The task is of our own making and the shipped model never saw it: rendered tables (any angle,
the four table surfaces, shadows, blur, noise, parts touching) of part types the renderer draws
but the shipped model was never trained on, lying among unlabelled distractor parts (clutter the
detector must learn to leave alone). ``--task new``: four new parts (resistor, ceramic and
electrolytic capacitor, TO-92 transistor) among LEDs, fuses, DIP ICs and the paper's three parts;
``--task mixed``: the paper's three parts plus a new one (resistor), so the fine-tuned model
keeps three of its class rows by name, among LEDs and fuses. Training set: ``--train`` images
(default 80, the paper's dataset size is 60-100), validation ``--val`` (20; ``best.pt`` is the
best of its checks), a separate test set ``--test`` (100) for the table.

Both runs go through ``sorter-train`` itself: the fine-tune is ``--data --val --init MODEL
--minutes M`` (the shipped fine-tuning [train]), the from-scratch run the same network (the
model's [model] table) with that [train] at the from-scratch learning rate (4e-4, warm-up 100,
as the shipped model was trained) and the same ``--minutes``. Prints a markdown table.

    nice -n 10 .venv/bin/python benchmarks/finetune.py [--minutes 20] [--task new|mixed]
        [--train 80] [--val 20] [--test 100] [--work DIR] [--threads 1] [--json OUT]
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import torch

from sorter_gui import shipped
from sorter_gui.config import save_toml
from sorter_gui.fileio import atomic_write_json
from sorter_gui.sim.synth_dataset import write_synth_dataset
from sorter_gui.vision.dataset import ANNOTATIONS_FILE, CocoDataset
from sorter_gui.vision.diffddet import load_detector
from sorter_gui.vision.diffddet.config import RunConfig, load_run_config
from sorter_gui.vision.diffddet.finetune import finetune_model_config
from sorter_gui.vision.diffddet.train_cli import main as train_main
from sorter_gui.vision.diffddet.validate import EVAL_SCORE_THRESHOLD
from sorter_gui.vision.evaluate import detect_dataset, evaluate_report

WIDTH, HEIGHT = 640, 512
PAPER = ("stabilivolt", "drcode", "inductance")
#: task → (catalogue, unlabelled distractors)
TASKS: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    "new": (
        ("resistor", "ceramic_capacitor", "electrolytic_capacitor", "to92_transistor"),
        ("led", "fuse", "dip_ic", *PAPER),
    ),
    "mixed": ((*PAPER, "resistor"), ("led", "fuse")),
}
SEEDS = {"train": 51_001, "val": 52_002, "test": 53_003}
SCRATCH_LR, SCRATCH_WARMUP = 4e-4, 100


def render(folder: Path, count: int, seed: int, parts: tuple[str, ...], clutter: tuple[str, ...]):
    """The dataset in ``folder``, rendered unless a matching one is already there."""
    if (folder / ANNOTATIONS_FILE).is_file():
        found = CocoDataset.load(folder)
        info = found.info
        if (info.get("seed"), info.get("images"), found.categories) == (seed, count, parts):
            return found
    return write_synth_dataset(
        folder, count, seed, WIDTH, HEIGHT, workers=1, catalogue=parts, distractors=clutter
    )


def scratch_config(init: Path, path: Path) -> Path:
    """The fine-tune's network (from ``init``) with the from-scratch learning rate."""
    tune = load_run_config(shipped.detector_config("finetune"))
    train = tune.train.model_copy(update={"lr": SCRATCH_LR, "warmup_iterations": SCRATCH_WARMUP})
    save_toml(path, RunConfig(model=finetune_model_config(init), train=train))
    return path


def run(args: list[str], out: Path) -> dict[str, Any]:
    started = time.perf_counter()
    code = train_main([*args, "--out", str(out), "--no-progress"])
    if code != 0:
        raise SystemExit(f"sorter-train {' '.join(args)} failed with exit status {code}")
    summary = json.loads((out / "summary.json").read_text())
    summary["wall_s"] = time.perf_counter() - started
    return summary


def score(model: Path, test: CocoDataset) -> dict[str, Any]:
    detector = load_detector(model, score_threshold=EVAL_SCORE_THRESHOLD)
    found, seconds = detect_dataset(detector, test)
    report = evaluate_report(test, found)
    m = report.metrics
    return {
        "ap50": {n: m["per_class"][n]["ap50"] for n in test.categories},
        "map50": m["category"]["map50"],
        "map50_dir": m["category_direction"]["map50"],
        "direction_accuracy": m["direction_accuracy"],
        "angle_median_deg": None if m["angle"] is None else m["angle"]["median_deg"],
        "ms_per_image": 1000.0 * sum(seconds) / max(len(seconds), 1),
    }


def pct(value: float | None) -> str:
    return "n/a" if value is None else f"{100.0 * value:.1f}"


def table(rows: list[dict[str, Any]], parts: tuple[str, ...]) -> str:
    head = ["method", "minutes", "iterations"] + [f"AP50 {p}" for p in parts]
    head += ["mAP50", "mAP50 cat x dir", "direction acc.", "angle error (median)"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * 2 + "---:|" * (len(head) - 2)]
    for r in rows:
        s = r["score"]
        angle = "n/a" if s["angle_median_deg"] is None else f"{s['angle_median_deg']:.1f}°"
        cells = [r["method"], r["minutes"], r["iterations"]]
        cells += [pct(s["ap50"][p]) for p in parts]
        cells += [pct(s["map50"]), pct(s["map50_dir"]), pct(s["direction_accuracy"]), angle]
        lines.append("| " + " | ".join(str(c) for c in cells) + " |")
    return "\n".join(lines)


def fail(message: str) -> int:
    print(f"finetune: {message}", file=sys.stderr)
    return 2


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--minutes", type=float, default=20.0, help="budget of each run (default 20)")
    ap.add_argument("--task", choices=sorted(TASKS), default="new")
    ap.add_argument("--train", type=int, default=80, help="training images (default 80)")
    ap.add_argument("--val", type=int, default=20, help="validation images (default 20)")
    ap.add_argument("--test", type=int, default=100, help="test images (default 100)")
    ap.add_argument("--init", type=Path, default=shipped.model_file(), help="model to fine-tune")
    ap.add_argument("--work", type=Path, default=None, help="data and run folders (default tmp)")
    ap.add_argument("--threads", type=int, default=1, help="torch threads (default 1)")
    ap.add_argument("--json", type=Path, default=None, help="also write the figures here")
    args = ap.parse_args(argv)
    if args.minutes <= 0 or min(args.train, args.val, args.test) < 1 or args.threads < 1:
        return fail("--minutes, --train, --val, --test and --threads must be positive")
    torch.set_num_threads(args.threads)
    parts, clutter = TASKS[args.task]
    work = args.work or Path(tempfile.mkdtemp(prefix="sorter-finetune-"))
    data = work / "data" / args.task
    sets = {
        split: render(data / split, count, SEEDS[split], parts, clutter)
        for split, count in (("train", args.train), ("val", args.val), ("test", args.test))
    }
    runs = work / "runs" / f"{args.task}_{args.minutes:g}min"
    if runs.exists() and any(runs.iterdir()):
        return fail(f"{runs} already holds runs; remove it or pass another --work")
    common = ["--data", str(sets["train"].root), "--val", str(sets["val"].root)]
    budget = ["--minutes", f"{args.minutes:g}"]
    rows = []
    if set(PAPER) <= set(parts):
        rows.append(
            {
                "method": "shipped model, no training",
                "minutes": 0,
                "iterations": 0,
                "score": score(args.init, sets["test"]),
            }
        )
    arms = (
        ("fine-tuned from the shipped model", [*common, "--init", str(args.init), *budget]),
        (
            "from scratch, same network",
            [*common, "--config", str(scratch_config(args.init, work / "scratch.toml")), *budget],
        ),
    )
    for method, arm in arms:
        out = runs / ("finetune" if "--init" in arm else "scratch")
        summary = run(arm, out)
        rows.append(
            {
                "method": method,
                "minutes": f"{summary['elapsed_s'] / 60:.1f}",
                "iterations": summary["iterations"],
                "score": score(out / "best.pt", sets["test"]),
                "summary": summary,
            }
        )
    n_parts = sum(len(ds.annotations) for ds in sets.values())
    print(
        f"\n### Fine-tuning, task '{args.task}': {args.minutes:g} CPU minutes per run\n\n"
        f"{len(parts)} parts ({', '.join(parts)}) among unlabelled {', '.join(clutter)}; "
        f"{args.train} training / {args.val} validation / {args.test} test images at "
        f"{WIDTH}x{HEIGHT} ({n_parts} labelled parts in all); torch {torch.__version__}, "
        f"{args.threads} torch thread(s), {platform.processor() or platform.machine()}; AP on "
        f"the test set at score >= {EVAL_SCORE_THRESHOLD}, 1 DDIM step; each run's best.pt.\n"
    )
    print(table(rows, parts))
    if args.json is not None:
        atomic_write_json(args.json, {"task": args.task, "minutes": args.minutes, "rows": rows})
    return 0


if __name__ == "__main__":
    sys.exit(main())
