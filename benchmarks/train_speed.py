"""Fine-tuning speed: iterations per minute of ``train`` (the code path of ``sorter-train
--init``) for each torch thread count, with and without the batch-prefetching thread
(``[train] num_workers``).

Each setting runs ``--iterations`` iterations of a fine-tune from ``--init`` (default: the shipped
model) on ``--data`` (a COCO folder, e.g. a Teach import of real photos), no validation, in
rounds that take the settings in turn, so a machine whose load changes meanwhile weighs on
them alike. The first ``--warmup`` iterations of each run are not counted. Prints a markdown
table with the load average before and after.

    .venv/bin/python benchmarks/train_speed.py --data DIR [--iterations 40] [--rounds 2]
        [--threads 1 2] [--workers 0 1] [--json OUT]
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import platform
import statistics
import sys
import tempfile
from pathlib import Path
from typing import Any

from sorter_gui import shipped
from sorter_gui.fileio import atomic_write_json
from sorter_gui.vision.dataset import CocoDataset
from sorter_gui.vision.diffddet.config import RunConfig, TrainConfig
from sorter_gui.vision.diffddet.finetune import finetune_model_config
from sorter_gui.vision.diffddet.train import train


def one_run(
    data: CocoDataset, init: Path, threads: int, workers: int, args: argparse.Namespace
) -> list[float]:
    """Seconds per iteration of each logged window after the warm-up."""
    cfg = RunConfig(
        model=finetune_model_config(init),
        train=TrainConfig(
            iterations=args.iterations,
            batch_size=4,
            lr=2e-4,
            warmup_iterations=10,
            checkpoint_every=10_000,
            log_every=5,
            threads=threads,
            num_workers=workers,
        ),
    )
    with tempfile.TemporaryDirectory(prefix="train_speed_") as work:
        train(cfg, data, Path(work) / "run", init=init)
        lines = (Path(work) / "run" / "losses.jsonl").read_text().splitlines()
    rows = [json.loads(line) for line in lines]
    return [r["s_per_it"] for r in rows if r["iteration"] > args.warmup]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, required=True, help="training set (COCO folder)")
    ap.add_argument("--init", type=Path, default=shipped.model_file(), help="checkpoint")
    ap.add_argument("--iterations", type=int, default=40)
    ap.add_argument("--warmup", type=int, default=10)
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--workers", type=int, nargs="+", default=[0, 1], choices=(0, 1))
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args(argv)
    data = CocoDataset.load(args.data)
    settings = list(itertools.product(args.threads, args.workers))
    timings: dict[tuple[int, int], list[float]] = {s: [] for s in settings}
    load_before = os.getloadavg()
    for _ in range(args.rounds):
        for threads, workers in settings:
            timings[(threads, workers)] += one_run(data, args.init, threads, workers, args)
    load_after = os.getloadavg()
    rows: list[dict[str, Any]] = []
    print(
        f"{args.data} ({len(data.images)} images), --init {args.init.name}, "
        f"{args.iterations} iterations x {args.rounds} rounds per setting; "
        f"{platform.processor() or platform.machine()}, {os.cpu_count()} CPUs; "
        f"load average {load_before[0]:.1f} -> {load_after[0]:.1f}\n"
    )
    print("| torch threads | batch prefetch thread | s / iteration (median) | iterations / min |")
    print("|---:|---|---:|---:|")
    for (threads, workers), spi in timings.items():
        median = statistics.median(spi)
        rows.append({"threads": threads, "prefetch": bool(workers), "s_per_it": median})
        print(f"| {threads} | {'yes' if workers else 'no'} | {median:.2f} | {60 / median:.1f} |")
    if args.json is not None:
        atomic_write_json(
            args.json, {"rows": rows, "load_before": load_before, "load_after": load_after}
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
