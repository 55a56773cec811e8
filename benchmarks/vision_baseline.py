"""Benchmark of the classical baseline detector on the fixed synthetic test set.

Scores ``ClassicDetector`` on the 200-image seeded test set (``sorter_gui.sim.testset``) at
640x512 (the resolution the DiffDDet benchmark uses, so the rows compare) and at 1280x1024
(the camera's), and times ``detect`` per 1280x1024 frame. Prints markdown tables.

    .venv/bin/python benchmarks/vision_baseline.py [--cache DIR] [--images 200] [--json OUT]

The test sets are generated on first use into DIR (default: $SORTER_TESTSET_CACHE or
/tmp/sorter_gui_testsets) and reused afterwards.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

from sorter_gui.fileio import atomic_write_json
from sorter_gui.sim.testset import TEST_SET_IMAGES, TEST_SET_SEED, make_test_set, testset_dir
from sorter_gui.vision.classic import ClassicDetector
from sorter_gui.vision.dataset import CocoDataset
from sorter_gui.vision.evaluate import detect_dataset, evaluate_report

RESOLUTIONS = ((640, 512), (1280, 1024))


def pct(value: float | None) -> str:
    return "n/a" if value is None else f"{100.0 * value:.1f}"


def measure_latency(
    detector: ClassicDetector, dataset: CocoDataset, wall: list[float]
) -> dict[str, float]:
    """Wall time per frame (from the scoring run) and CPU time per frame (a second pass; all
    threads of this process, so other processes' load does not inflate it)."""
    cpu = []
    for entry in dataset.images:
        image = dataset.read_image(entry)
        started = time.process_time()
        detector.detect(image)
        cpu.append(time.process_time() - started)
    ms = np.array(wall) * 1000.0
    return {
        "mean_ms": float(ms.mean()),
        "median_ms": float(np.median(ms)),
        "p95_ms": float(np.percentile(ms, 95)),
        "cpu_mean_ms": float(np.mean(cpu) * 1000.0),
        "frames": len(ms),
        "load_average_1min": os.getloadavg()[0],
        "cpus": os.cpu_count() or 0,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--cache", type=Path, default=None, help="test-set cache folder")
    parser.add_argument("--images", type=int, default=TEST_SET_IMAGES)
    parser.add_argument("--seed", type=int, default=TEST_SET_SEED)
    parser.add_argument("--workers", type=int, default=None, help="processes for generation")
    parser.add_argument("--json", type=Path, default=None, help="also write the figures here")
    args = parser.parse_args(argv)

    detector = ClassicDetector()
    rows = []
    latency: dict[str, float] = {}
    per_class = {}
    for width, height in RESOLUTIONS:
        started = time.perf_counter()
        dataset = make_test_set(
            testset_dir(args.images, args.seed, width, height, args.cache),
            args.images,
            args.seed,
            width,
            height,
            workers=args.workers,
        )
        prepared = time.perf_counter() - started
        print(
            f"test set {width}x{height}: {len(dataset)} images, {len(dataset.annotations)} "
            f"parts ({prepared:.1f} s to generate or load)",
            file=sys.stderr,
        )
        detector.detect(dataset.read_image(dataset.images[0]))  # warm-up
        found, seconds = detect_dataset(detector, dataset)
        report = evaluate_report(dataset, found)
        m = report.metrics
        rows.append((f"{width}x{height}", len(dataset), report.ground_truth, m))
        per_class[f"{width}x{height}"] = m["per_class"]
        if (width, height) == (1280, 1024):
            latency = measure_latency(detector, dataset, seconds)

    print(
        f"\nClassical baseline on the synthetic test set (seed {args.seed}, {args.images} "
        "images), metrics in %\n"
    )
    print(
        "| test set | images | parts | (a) mAP50 | (a) mAP50:95 | (b) mAP50 | (b) mAP50:95 |"
        " (c) direction acc. |"
    )
    print("|---|---:|---:|---:|---:|---:|---:|---:|")
    for name, images, parts, m in rows:
        print(
            f"| {name} | {images} | {parts} | {pct(m['category']['map50'])} | "
            f"{pct(m['category']['map50_95'])} | {pct(m['category_direction']['map50'])} | "
            f"{pct(m['category_direction']['map50_95'])} | {pct(m['direction_accuracy'])} |"
        )
    print(
        "\n(a) category only, (b) category x direction as 12 classes (the paper's Table II "
        "metric), (c) direction accuracy on matched detections (IoU >= 0.5, same category)\n"
    )
    print("| class | AP50 640x512 | AP50 1280x1024 |")
    print("|---|---:|---:|")
    for name in per_class["640x512"]:
        if not name[-1].isdigit():
            print(
                f"| {name} | {pct(per_class['640x512'][name]['ap50'])} | "
                f"{pct(per_class['1280x1024'][name]['ap50'])} |"
            )
    machine = platform.processor() or platform.machine()
    print(
        f"\nLatency per 1280x1024 frame ({latency['frames']} frames, one process, {machine}, "
        f"{latency['cpus']} CPUs, load average {latency['load_average_1min']:.1f}):\n"
    )
    print("| detector | mean ms | median ms | p95 ms | frames/s (mean) | CPU ms per frame |")
    print("|---|---:|---:|---:|---:|---:|")
    print(
        f"| classic | {latency['mean_ms']:.1f} | {latency['median_ms']:.1f} | "
        f"{latency['p95_ms']:.1f} | {1000.0 / latency['mean_ms']:.1f} | "
        f"{latency['cpu_mean_ms']:.1f} |"
    )
    if args.json is not None:
        atomic_write_json(
            args.json,
            {
                "seed": args.seed,
                "images": args.images,
                "metrics": {name: m for name, _, _, m in rows},
                "latency_1280x1024": latency,
            },
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
