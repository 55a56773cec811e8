"""The paper's Table II and beyond: DiffDDet against its ablations and the classical detector.

On the fixed, seeded 200-image synthetic test sets (``sorter_gui.sim.testset``, never
trained on): the paper-mode set at 640x512 (Table II: mAP50 on category x direction, the
paper's metric, mAP50 and mAP50:95 on category, direction accuracy, and CPU latency per
640x512 frame, wall time of ``detect`` with the image already read, at 1 and 4 DDIM steps),
and beyond the paper the same scenes at 1280x1024, then parts at any angle at 640x512 and at
16:9 (1280x720), with the angle error of the matched detections. Prints markdown tables.

    .venv/bin/python benchmarks/detector.py [--model resources/models/diffddet.pt]
        [--ablation "plain focal=runs/abl_focal/best.pt" ...] [--images 200]
        [--sets paper640,paper1280,any640,any169] [--latency-frames 50] [--threads 2]
        [--json OUT]
    .venv/bin/python benchmarks/detector.py --breakdown [--latency-frames 20]
    .venv/bin/python benchmarks/detector.py --runtimes [--sets paper640,paper1280,any640]

``--breakdown``: the shipped model's per-frame time by stage (letterbox, backbone, head, box
renewal and NMS, the refiner's crops and its network) at 640x512 and 1280x1024, 1 step, on
eager PyTorch and, when its export is beside it (``sorter-train export --format onnx``), on
ONNX Runtime, the frames interleaved so both paths see the same machine load.
``--runtimes``: that, then cat x dir mAP50 and the angle error of both paths on the test sets,
their differences, and the issue's targets for the exported path.

Detections for mAP use a low score threshold (0.05) so that the whole precision-recall curve
counts; the product runs at 0.5.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch

from sorter_gui import shipped
from sorter_gui.fileio import atomic_write_json
from sorter_gui.sim.testset import TEST_SET_IMAGES, TEST_SET_SEED, make_test_set, testset_dir
from sorter_gui.vision.classic import ClassicDetector
from sorter_gui.vision.dataset import CocoDataset
from sorter_gui.vision.detection import Detection, Detector
from sorter_gui.vision.diffddet import CheckpointError, DiffDDetDetector, load_detector
from sorter_gui.vision.diffddet.detector import STAGES
from sorter_gui.vision.diffddet.validate import EVAL_SCORE_THRESHOLD, subset
from sorter_gui.vision.evaluate import detect_dataset, evaluate, evaluate_report

WIDTH, HEIGHT = 640, 512
DEFAULT_MODEL = shipped.model_file()
#: name → (angles, width, height, what it is)
TEST_SETS = {
    "paper640": ("paper", 640, 512, "paper mode, 640x512 (Table II)"),
    "paper1280": ("paper", 1280, 1024, "paper mode, 1280x1024"),
    "any640": ("any", 640, 512, "any angle, 640x512"),
    "any169": ("any", 1280, 720, "any angle, 16:9 1280x720"),
}


def pct(value: float | None) -> str:
    return "n/a" if value is None else f"{100.0 * value:.2f}"


def score(
    detector: Detector, dataset: CocoDataset
) -> tuple[dict[str, Any], list[float], dict[int, list[Detection]]]:
    found, seconds = detect_dataset(detector, dataset)
    return evaluate(dataset, found), seconds, found


def operating_points(
    dataset: CocoDataset, found: dict[int, list[Detection]], thresholds: tuple[float, ...]
) -> list[dict[str, float]]:
    """Precision/recall (IoU >= 0.5, right category) and direction accuracy at score cut-offs."""
    points = []
    for t in thresholds:
        kept = {k: [d for d in v if d.score >= t] for k, v in found.items()}
        rep = evaluate_report(dataset, kept)
        points.append(
            {
                "threshold": t,
                "precision": rep.matched / rep.predictions if rep.predictions else 0.0,
                "recall": rep.matched / rep.ground_truth if rep.ground_truth else 0.0,
                "direction_accuracy": rep.direction_correct / rep.matched if rep.matched else 0.0,
            }
        )
    return points


def latency_ms(detector: Detector, dataset: CocoDataset, frames: int) -> float:
    _, seconds = detect_dataset(detector, subset(dataset, frames))
    return 1000.0 * statistics.median(seconds)


def row(name: str, metrics: dict[str, Any], lat1: float | None, lat4: float | None) -> dict:
    return {
        "model": name,
        "cat_dir_map50": metrics["category_direction"]["map50"],
        "cat_dir_map50_95": metrics["category_direction"]["map50_95"],
        "cat_map50": metrics["category"]["map50"],
        "cat_map50_95": metrics["category"]["map50_95"],
        "direction_accuracy": metrics["direction_accuracy"],
        "latency_1_ms": lat1,
        "latency_4_ms": lat4,
        "per_class": metrics["per_class"],
    }


def ms(value: float | None) -> str:
    return "n/a" if value is None else f"{value:.0f}"


def angle_cell(metrics: dict[str, Any]) -> str:
    a = metrics.get("angle")
    if not a:
        return "n/a | n/a | n/a | n/a"
    return (
        f"{a['median_deg']:.2f} | {a['p95_deg']:.2f} | {100 * a['within_5']:.1f} "
        f"| {100 * a['within_15']:.1f}"
    )


def beyond_markdown(results: dict[str, dict[str, dict[str, Any]]]) -> str:
    """model → set → metrics, as one table."""
    lines = [
        "| model | test set | mAP50 cat x dir | mAP50 cat | direction acc. "
        "| angle median ° | angle p95 ° | within 5° % | within 15° % |",
        "|---|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for model, by_set in results.items():
        for name, m in by_set.items():
            lines.append(
                f"| {model} | {TEST_SETS[name][3]} | {pct(m['category_direction']['map50'])} "
                f"| {pct(m['category']['map50'])} | {pct(m['direction_accuracy'])} "
                f"| {angle_cell(m)} |"
            )
    return "\n".join(lines)


def target_lines(main: dict[str, Any], by_set: dict[str, dict[str, Any]]) -> list[str]:
    """The issue's targets for the shipped model, met or not."""

    def check(label: str, value: float | None, ok: bool) -> str:
        shown = "n/a" if value is None else f"{value:.2f}"
        return f"- {label}: {shown} ({'met' if ok else 'not met'})"

    out = []
    for name in ("paper640", "paper1280"):
        if name in by_set:
            v = by_set[name]["category_direction"]["map50"] or 0.0
            out.append(check(f"cat x dir mAP50 >= 97 % on {name}", 100 * v, v >= 0.97))
    for name in ("any640", "any169"):
        if name in by_set:
            m = by_set[name]
            v = m["category"]["map50"] or 0.0
            out.append(check(f"category mAP50 >= 97 % on {name}", 100 * v, v >= 0.97))
            a = m.get("angle") or {}
            med, p95 = a.get("median_deg"), a.get("p95_deg")
            out.append(check(f"angle median <= 2° on {name}", med, med is not None and med <= 2))
            out.append(check(f"angle p95 <= 6° on {name}", p95, p95 is not None and p95 <= 6))
    acc = main["direction_accuracy"] or 0.0
    out.append(check("direction accuracy >= 99 % (paper640)", 100 * acc, acc >= 0.99))
    lat = main["latency_1_ms"]
    out.append(check("<= 200 ms per 640x512 frame at 1 step", lat, lat is not None and lat <= 200))
    return out


def markdown(rows: list[dict], images: int, threads: int) -> str:
    lines = [
        f"Fixed synthetic test set: {images} images, seed {TEST_SET_SEED}, {WIDTH}x{HEIGHT}; "
        f"CPU: {platform.processor() or platform.machine()}, torch threads {threads}.",
        "",
        "| model | mAP50 cat x dir | mAP50:95 cat x dir | mAP50 cat | mAP50:95 cat "
        "| direction acc. | ms/frame 1 step | ms/frame 4 steps |",
        "|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        lines.append(
            f"| {r['model']} | {pct(r['cat_dir_map50'])} | {pct(r['cat_dir_map50_95'])} "
            f"| {pct(r['cat_map50'])} | {pct(r['cat_map50_95'])} "
            f"| {pct(r['direction_accuracy'])} | {ms(r['latency_1_ms'])} "
            f"| {ms(r['latency_4_ms'])} |"
        )
    lines += ["", "AP50 per category (cat) for each model:", ""]
    lines.append("| model | stabilivolt | drcode | inductance |")
    lines.append("|---|---:|---:|---:|")
    for r in rows:
        pc = r["per_class"]
        lines.append(
            f"| {r['model']} | "
            + " | ".join(pct(pc[c]["ap50"]) for c in ("stabilivolt", "drcode", "inductance"))
            + " |"
        )
    with_points = [r for r in rows if r.get("operating_points")]
    if with_points:
        lines += ["", "Operating points (IoU >= 0.5, right category):", ""]
        lines.append("| model | score >= | precision | recall | direction acc. |")
        lines.append("|---|---:|---:|---:|---:|")
        for r in with_points:
            for p in r["operating_points"]:
                lines.append(
                    f"| {r['model']} | {p['threshold']:.1f} | {pct(p['precision'])} "
                    f"| {pct(p['recall'])} | {pct(p['direction_accuracy'])} |"
                )
    return "\n".join(lines)


def frames_of(dataset: CocoDataset, count: int) -> list[np.ndarray]:
    return [dataset.read_image(e) for e in subset(dataset, count).images]


def interleaved(
    detectors: dict[str, DiffDDetDetector], frames: list[np.ndarray]
) -> dict[str, dict[str, float]]:
    """Per detector: p50 ms per ``detect`` and the median ms of each stage, each frame run on
    every detector in turn (after two warm-up frames), so all see the same machine load."""
    for det in detectors.values():
        for frame in frames[:2]:
            det.detect(frame)
    seconds: dict[str, list[float]] = {k: [] for k in detectors}
    stages: dict[str, list[dict[str, float]]] = {k: [] for k in detectors}
    for frame in frames:
        for name, det in detectors.items():
            start = time.perf_counter()
            det.detect(frame)
            seconds[name].append(time.perf_counter() - start)
            stages[name].append(det.last_timings)
    out = {}
    for name in detectors:
        row = {s: 1000 * statistics.median(t[s] for t in stages[name]) for s in STAGES}
        row["p50"] = 1000 * statistics.median(seconds[name])
        out[name] = row
    return out


def runtime_detectors(path: Path, threshold: float) -> dict[str, DiffDDetDetector]:
    out = {"torch": load_detector(path, steps=1, score_threshold=threshold, runtime="torch")}
    fast = load_detector(path, steps=1, score_threshold=threshold)
    if fast.runtime != "torch":
        out[fast.runtime] = fast
    else:
        print(f"benchmarks/detector.py: {path} has no usable export: eager only", file=sys.stderr)
    return out


def breakdown_markdown(by_size: dict[str, dict[str, dict[str, float]]]) -> str:
    cols = [(size, rt) for size, rows in by_size.items() for rt in rows]
    lines = [
        "| stage | " + " | ".join(f"{rt} {size} ms" for size, rt in cols) + " |",
        "|---|" + "---:|" * len(cols),
    ]
    for stage in (*STAGES, "p50"):
        label = "total (p50 of detect)" if stage == "p50" else stage
        cells = " | ".join(f"{by_size[size][rt][stage]:.1f}" for size, rt in cols)
        lines.append(f"| {label} | {cells} |")
    for size, rows in by_size.items():
        if "torch" in rows and len(rows) > 1:
            for rt, r in rows.items():
                if rt != "torch":
                    lines.append(
                        f"\n{size}: {rt} {rows['torch']['p50'] / r['p50']:.2f}x faster than eager"
                    )
    return "\n".join(lines)


def angle_mean(dataset: CocoDataset, found: dict[int, list[Detection]]) -> float | None:
    errors = evaluate_report(dataset, found).angle_errors
    return float(np.mean(errors)) if len(errors) else None


def compare_runtimes(
    path: Path, sets: dict[str, CocoDataset], frames: int, accuracy: bool
) -> dict[str, Any]:
    """The breakdown at both frame sizes (at the product's score threshold, 0.5: the refiner
    reads as many crops as it does in the cell) and, with ``accuracy``, both paths on every
    set (at the evaluation threshold)."""
    detectors = runtime_detectors(path, 0.5)
    by_size = {
        f"{TEST_SETS[n][1]}x{TEST_SETS[n][2]}": interleaved(detectors, frames_of(sets[n], frames))
        for n in ("paper640", "paper1280")
    }
    print(breakdown_markdown(by_size))
    print(f"\n(load average {os.getloadavg()[0]:.2f} after the latency runs)")
    result: dict[str, Any] = {"latency": by_size, "accuracy": {}}
    if not accuracy:
        return result
    lines = [
        "| runtime | test set | mAP50 cat x dir | angle median ° | angle p95 ° | angle mean ° |",
        "|---|---|---:|---:|---:|---:|",
    ]
    for rt, det in runtime_detectors(path, EVAL_SCORE_THRESHOLD).items():
        for name, dataset in sets.items():
            metrics, _, found = score(det, dataset)
            a = metrics.get("angle") or {}
            entry = {
                "map50": metrics["category_direction"]["map50"],
                "angle_median": a.get("median_deg"),
                "angle_p95": a.get("p95_deg"),
                "angle_mean": angle_mean(dataset, found),
            }
            result["accuracy"].setdefault(rt, {})[name] = entry
            lines.append(
                f"| {rt} | {TEST_SETS[name][3]} | {pct(entry['map50'])} | "
                + " | ".join(
                    "n/a" if entry[k] is None else f"{entry[k]:.2f}"
                    for k in ("angle_median", "angle_p95", "angle_mean")
                )
                + " |"
            )
    print("\n" + "\n".join(lines))
    print("\n" + "\n".join(runtime_targets(result)))
    return result


def runtime_targets(result: dict[str, Any]) -> list[str]:
    """The issue's targets for the exported path against eager, met or not."""
    lat, acc = result["latency"], result["accuracy"]
    fast = next((rt for rt in acc if rt != "torch"), None)
    if fast is None:
        return ["- no exported path to compare"]

    def check(label: str, value: float, ok: bool) -> str:
        return f"- {label}: {value:.2f} ({'met' if ok else 'not met'})"

    small, large = lat["640x512"], lat["1280x1024"]
    out = [
        check("p50 ms at 640x512 <= 60", small[fast]["p50"], small[fast]["p50"] <= 60),
        check("speed-up at 640x512 >= 2.8x", r := small["torch"]["p50"] / small[fast]["p50"],
              r >= 2.8),
        check("speed-up at 1280x1024 >= 2.5x", r := large["torch"]["p50"] / large[fast]["p50"],
              r >= 2.5),
    ]  # fmt: skip
    for name, eager in acc["torch"].items():
        other = acc[fast][name]
        d = 100 * abs(other["map50"] - eager["map50"])
        out.append(check(f"|delta mAP50| points on {name} <= 0.3", d, d <= 0.3))
        for key in ("angle_median", "angle_mean"):
            if eager[key] is not None and other[key] is not None:
                d = abs(other[key] - eager[key])
                out.append(check(f"|delta {key}| ° on {name} <= 0.2", d, d <= 0.2))
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", type=Path, default=DEFAULT_MODEL, help="the shipped DiffDDet")
    ap.add_argument("--name", default="DiffDDet (SFCL), shipped", help="its row's name")
    # the shipped model's rows: direction from its measured angle (the product), and from its
    # SFCL direction head (the paper's output)
    ap.add_argument(
        "--ablation", action="append", default=[], metavar="NAME=PATH",
        help="another checkpoint to score (repeatable), e.g. 'plain focal=runs/x/best.pt'",
    )  # fmt: skip
    ap.add_argument("--images", type=int, default=TEST_SET_IMAGES)
    ap.add_argument(
        "--sets",
        default=",".join(TEST_SETS),
        help=f"test sets beyond Table II, comma separated, of {', '.join(TEST_SETS)}",
    )
    ap.add_argument("--latency-frames", type=int, default=50)
    ap.add_argument("--threads", type=int, default=2, help="torch CPU threads")
    ap.add_argument("--cache", type=Path, default=None, help="test-set cache folder")
    ap.add_argument("--no-classic", action="store_true")
    ap.add_argument("--four-step-map", action="store_true", help="4-step mAP too (shipped model)")
    ap.add_argument("--json", type=Path, help="also write the figures as JSON")
    ap.add_argument("--breakdown", action="store_true", help="per-stage times, eager and export")
    ap.add_argument("--runtimes", action="store_true", help="eager against export: speed, mAP")
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    if args.breakdown or args.runtimes:
        if args.sets == ",".join(TEST_SETS):
            args.sets = "paper640,paper1280,any640"
        args.sets = ",".join(dict.fromkeys(["paper1280", *args.sets.split(",")]))
    wanted = [n.strip() for n in args.sets.split(",") if n.strip()]
    unknown = [n for n in wanted if n not in TEST_SETS]
    if unknown:
        print(f"benchmarks/detector.py: unknown --sets {unknown}", file=sys.stderr)
        return 2
    sets = {}
    for name in dict.fromkeys(["paper640", *wanted]):
        angles, w, h, _ = TEST_SETS[name]
        out_dir = testset_dir(args.images, TEST_SET_SEED, w, h, args.cache, angles=angles)
        sets[name] = make_test_set(out_dir, images=args.images, width=w, height=h, angles=angles)
    dataset = sets["paper640"]
    if args.breakdown or args.runtimes:
        print(f"torch threads {args.threads}; load average {os.getloadavg()[0]:.2f}; 1 step\n")
        result = compare_runtimes(args.model, sets, args.latency_frames, args.runtimes)
        if args.json:
            atomic_write_json(args.json, result)
        return 0
    models: list[tuple[str, Path]] = [(args.name, args.model)]
    for item in args.ablation:
        name, sep, path = item.partition("=")
        if not sep:
            print(
                f"benchmarks/detector.py: --ablation {item!r}: expected NAME=PATH", file=sys.stderr
            )
            return 2
        models.append((name, Path(path)))
    rows = []
    beyond: dict[str, dict[str, dict[str, Any]]] = {}
    for name, path in models:
        try:
            det1 = load_detector(path, steps=1, score_threshold=EVAL_SCORE_THRESHOLD)
            det4 = load_detector(path, steps=4, score_threshold=EVAL_SCORE_THRESHOLD)
        except CheckpointError as exc:
            print(f"benchmarks/detector.py: {exc}", file=sys.stderr)
            return 2
        metrics, seconds, found = score(det1, dataset)
        beyond[name] = {"paper640": metrics}
        for set_name in wanted:
            if set_name != "paper640":
                beyond[name][set_name] = score(det1, sets[set_name])[0]
        lat1 = 1000.0 * statistics.median(seconds)
        lat4 = latency_ms(det4, dataset, args.latency_frames)
        rows.append(row(name, metrics, lat1, lat4))
        rows[-1]["operating_points"] = operating_points(dataset, found, (0.3, 0.5))
        if not rows[:-1]:  # the shipped model: its direction head's own classes too
            det1.direction_from = "head"
            mh, _, _ = score(det1, dataset)
            rows.append(row(f"{name}, direction from its head", mh, None, None))
            det1.direction_from = "angle"
        if args.four_step_map and len(rows) == 2:  # the shipped model only
            m4, _, _ = score(det4, dataset)
            rows.append(row(f"{name}, 4 steps", m4, None, lat4))
        print(f"scored {name} ({path})", file=sys.stderr, flush=True)
    if not args.no_classic:
        classic = ClassicDetector()
        metrics, seconds, _ = score(classic, dataset)
        rows.append(row("classical (vision.classic)", metrics, 1000 * statistics.median(seconds),
                        None))  # fmt: skip
        beyond["classical"] = {
            n: metrics if n == "paper640" else score(classic, sets[n])[0] for n in wanted
        }
    print(markdown(rows, len(dataset), args.threads))
    print("\nBeyond the paper (1 step; angle error on matched detections):\n")
    print(beyond_markdown(beyond))
    print("\nTargets for the shipped model:\n")
    print("\n".join(target_lines(rows[0], beyond[models[0][0]])))
    if args.json:
        atomic_write_json(args.json, {"images": len(dataset), "rows": rows, "beyond": beyond})
    return 0


if __name__ == "__main__":
    os.environ.setdefault("OMP_NUM_THREADS", "2")
    sys.exit(main())
