"""Sorting jobs on the hostile simulated table, scored from outside by the sim's own truth.

Seeded hostile tables (``[sim] table = "hostile"``: 24 parts, half of them touching another,
heaps, 3 strangers, a random surface, drifting light, flicker, glints, jaws that take room),
each sorted by the real ``sorter-job`` code path (``build_cell`` + ``run_job``, the shipped
config otherwise) with each detector, the arm's clock sped up. Scored by ``SimWorld.sim_truth``
(what ``sorter-job --json`` prints as ``sim_truth``): catalogue parts sorted into their own
bin, strangers in any bin, parts in a wrong bin, first-attempt grasp success (parts picked at
the first grasp aimed at them, of the parts grasped at), grasps at a covered part, grasps more
than 3 mm from any part's centre (``--bump-px``: after the camera is bumped), why the parts
left are left, the job's singulation pushes, and the job's software time (wall time less arm
time) beside the arm's time at real speed (the arm's clock runs ``TIME_SCALE`` fast here).
Prints one markdown table, both detectors in it.

    .venv/bin/python benchmarks/hostile.py [--tables 20] [--parts 24] [--strangers 3]
        [--detector diffddet|classic] [--model CHECKPOINT] [--bump-px 0] [--json OUT]
"""

from __future__ import annotations

import argparse
import collections
import logging
import os
import platform
import sys
import time
from pathlib import Path
from typing import Any

from sorter_gui import shipped
from sorter_gui.cell.backends import build_cell, force_sim
from sorter_gui.cell.job_cli import run_job
from sorter_gui.config import load_app_config
from sorter_gui.fileio import atomic_write_json

TIME_SCALE = 0.02
DETECTORS = ("classic", "diffddet")


def run(seed: int, detector: str, args: argparse.Namespace) -> dict[str, Any]:
    config = force_sim(load_app_config(args.config))
    sim = {"seed": seed, "parts": args.parts, "table": "hostile", "strangers": args.strangers}
    if args.bump_px:
        sim |= {"bump_px": args.bump_px, "bump_at_pick": args.bump_at_pick}
    config = config.model_copy(
        update={
            "sim": config.sim.model_copy(update=sim),
            "arm": config.arm.model_copy(update={"time_scale": TIME_SCALE}),
            "detector": config.detector.model_copy(update=_detector(detector, args)),
        }
    )
    parts = build_cell(config)
    started = time.perf_counter()
    summary = run_job(parts, None, object())
    return {
        "seed": seed,
        "detector": detector,
        "detector_class": type(parts.detector).__name__,
        "state": summary["state"],
        "truth": parts.world.sim_truth(),
        "seconds": time.perf_counter() - started,
        "arm_seconds": summary.get("arm_seconds", 0.0),
        "wall_seconds": summary.get("wall_seconds", 0.0),
        "left_listed": summary.get("left", []),
        "pushes": len(summary.get("pushes", [])),
        "events": list(parts.world.events),
        "table": [
            {
                "id": p.id,
                "part": p.category_name,
                "x_mm": round(p.x_mm, 1),
                "y_mm": round(p.y_mm, 1),
            }
            for p in parts.world.parts
        ],
        "reason": summary.get("reason", ""),
    }


def _detector(kind: str, args: argparse.Namespace) -> dict[str, Any]:
    """The detector's config: ``kind``, and DiffDDet's checkpoint when ``--model`` names one."""
    update: dict[str, Any] = {"kind": kind}
    if kind == "diffddet" and args.model is not None:
        update["model"] = args.model
    return update


def row(detector: str, runs: list[dict[str, Any]]) -> str:
    truths = [r["truth"] for r in runs]
    total = sum(t["catalogue_parts"] for t in truths)
    sorted_ok = sum(t["sorted"] for t in truths)
    wrong = sum(t["wrong_bin"] for t in truths)
    strangers = sum(t["strangers_binned"] for t in truths)
    tried = sum(t["grasps"]["parts_tried"] for t in truths)
    first = sum(t["grasps"]["first_attempt_ok"] for t in truths)
    covered = sum(t["grasps"]["on_covered"] for t in truths)
    astray = sum(t["grasps"]["astray"] for t in truths)
    grasps = sum(t["grasps"]["tried"] for t in truths)
    reasons = collections.Counter(e["reason"] for t in truths for e in t["left"])
    left = ", ".join(f"{k} {v}" for k, v in sorted(reasons.items())) or "none"
    seconds = sum(r["seconds"] for r in runs) / max(len(runs), 1)
    # the job's own time (looks, plans, records) beside the arm's at real speed (the arm's
    # clock runs TIME_SCALE fast here, the software's does not)
    software = sum(r["wall_seconds"] - r["arm_seconds"] for r in runs)
    arm_real = sum(r["arm_seconds"] for r in runs) / TIME_SCALE
    pushes = sum(r["pushes"] for r in runs)
    return (
        f"| {detector} ({runs[0]['detector_class']}) | {len(runs)} | "
        f"{100 * sorted_ok / max(total, 1):.1f} % ({sorted_ok}/{total}) | {strangers} | {wrong} | "
        f"{100 * first / max(tried, 1):.1f} % ({first}/{tried}) | {grasps} | {covered} | "
        f"{astray} | {left} | {pushes} | {software / len(runs):.0f} s = "
        f"{100 * software / max(arm_real, 1e-9):.0f} % of {arm_real / len(runs):.0f} s | "
        f"{seconds:.0f} |"
    )


def report(results: dict[str, list[dict[str, Any]]], args: argparse.Namespace) -> str:
    seeds = [r["seed"] for r in next(iter(results.values()))]
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    bump = f", camera bumped {args.bump_px:g} px after {args.bump_at_pick} picks"
    lines = [
        f"Hostile simulated tables: {len(seeds)} tables (seeds {seeds[0]}..{seeds[-1]}) of "
        f"{args.parts} parts and {args.strangers} strangers each, heaps and touching parts, "
        f"drifting light, jaws of real size"
        + (bump if args.bump_px else "")
        + ("" if args.model is None else f"; DiffDDet model {args.model}")
        + f"; CPU {platform.processor() or platform.machine()}, load {load:.1f}.",
        "",
        "| detector | tables | sorted into own bin | strangers binned | wrong bin | "
        "first-attempt grasp success | grasps | grasps on covered parts | grasps > 3 mm off | "
        "left (sim's reason) | pushes | job software time / job (of the arm's at real "
        "speed) | s / job |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---|---:|---:|---:|",
        *(row(d, runs) for d, runs in results.items()),
        "",
        "Targets (issue 20): >= 98 % sorted, 0 strangers binned, 0 in a wrong bin, >= 95 % "
        "first-attempt success, 0 grasps on covered parts, job software <= 5 % of arm time.",
    ]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tables", type=int, default=20, help="seeded hostile tables")
    ap.add_argument("--first-seed", type=int, default=2000)
    ap.add_argument("--parts", type=int, default=24)
    ap.add_argument("--strangers", type=int, default=3)
    ap.add_argument("--bump-px", type=float, default=0.0, help="bump the camera mid-job")
    ap.add_argument("--bump-at-pick", type=int, default=8)
    ap.add_argument("--config", type=Path, default=shipped.config_file(), help="cell config")
    ap.add_argument("--detector", choices=DETECTORS, default=None, help="default: both")
    ap.add_argument(
        "--model", type=Path, default=None, help="a DiffDDet checkpoint (default: the shipped one)"
    )
    ap.add_argument("--json", type=Path, default=None, help="also write every job's truth")
    args = ap.parse_args(argv)
    if args.model is not None and not args.model.is_file():
        ap.error(f"--model {args.model}: no such file; expected a DiffDDet checkpoint (.pt)")
    logging.basicConfig(level=logging.ERROR)
    detectors = (args.detector,) if args.detector else DETECTORS
    results: dict[str, list[dict[str, Any]]] = {d: [] for d in detectors}
    for seed in range(args.first_seed, args.first_seed + args.tables):
        for detector in detectors:
            r = run(seed, detector, args)
            results[detector].append(r)
            t = r["truth"]
            print(
                f"seed {seed} {detector}: sorted {t['sorted']}/{t['catalogue_parts']}, "
                f"strangers binned {t['strangers_binned']}, wrong bin {t['wrong_bin']}, "
                f"{r['seconds']:.0f} s",
                file=sys.stderr,
                flush=True,
            )
    print(report(results, args))
    if args.json:
        atomic_write_json(args.json, results)
    return 0


if __name__ == "__main__":
    sys.exit(main())
