"""Sorting jobs on the simulated cell with parts at any angle: do the grasps hold?

Seeded any-angle tables (12 parts each, the shipped config otherwise: its detector, planner,
calibration path and retry rule), the simulated arm's clock sped up. The sim knows where every
part lies, so each grasp's angle error is measured against the truth. The tables are the kind
ones (``[sim] table = "apart"``, set here whatever the config says): the figures are compared
with earlier rounds', and a grasp's error is the angle's alone, not a neighbour's or a jaw's
(the hostile table, the simulated cell's default, is ``benchmarks/hostile.py``'s). Prints a
markdown table: jobs, picks, first-attempt success, retries, parts left, and the grasp angle error.

    .venv/bin/python benchmarks/jobs.py [--jobs 17] [--config CFG] [--angles any|paper]
        [--detector diffddet|classic] [--json OUT]
"""

from __future__ import annotations

import argparse
import logging
import math
import platform
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from sorter_gui import shipped
from sorter_gui.cell.backends import build_cell, force_sim
from sorter_gui.cell.job_cli import run_job
from sorter_gui.cell.job_events import PickOutcome
from sorter_gui.cell.tasks import PickTask
from sorter_gui.config import load_app_config
from sorter_gui.domain.angles import grasp_angle_error
from sorter_gui.domain.states import PickStatus
from sorter_gui.fileio import atomic_write_json
from sorter_gui.hardware.camera import Frame

TIME_SCALE = 0.02


class GraspLog:
    """Every pick attempt's final outcome (done, missed or failed), with the true part it went
    for (from the world at detection) and the grasp's angle error against it."""

    def __init__(self, world: Any) -> None:
        self.world = world
        self.truth: list[Any] = []
        self.by_attempt: dict[tuple[int, int], dict[str, Any]] = {}
        self.tried: set[str] = set()

    @property
    def attempts(self) -> list[dict[str, Any]]:
        return list(self.by_attempt.values())

    def detected(self, round: int, frame: Frame, tasks: Sequence[PickTask]) -> None:
        self.truth = list(self.world.parts)

    def pick_changed(self, outcome: PickOutcome) -> None:
        key = (outcome.round, outcome.seq)
        if key in self.by_attempt:
            self.by_attempt[key]["status"] = outcome.status
            return
        t = outcome.task
        near = [p for p in self.truth if math.hypot(p.x_mm - t.pick[0], p.y_mm - t.pick[1]) < 6]
        part = min(
            near, key=lambda p: math.hypot(p.x_mm - t.pick[0], p.y_mm - t.pick[1]), default=None
        )
        name = part.id if part is not None else f"none@{t.id}"
        self.by_attempt[key] = {
            "part": name,
            "first": name not in self.tried,
            "status": outcome.status,
            "angle_error_deg": None
            if part is None
            else grasp_angle_error(t.r, part.angle_deg, self.world.gripper_offset_deg),
        }
        self.tried.add(name)


def run(
    seed: int, config_path: Path, angles: str, detector: str | None, model: Path | None = None
) -> dict[str, Any]:
    config = force_sim(load_app_config(config_path))
    if model is not None:
        config = config.model_copy(
            update={"detector": config.detector.model_copy(update={"model": model})}
        )
    config = config.model_copy(
        update={
            "sim": config.sim.model_copy(update={"seed": seed, "angles": angles, "table": "apart"}),
            "arm": config.arm.model_copy(update={"time_scale": TIME_SCALE}),
            **(
                {"detector": config.detector.model_copy(update={"kind": detector})}
                if detector
                else {}
            ),
        }
    )
    parts = build_cell(config)
    events = GraspLog(parts.world)
    started = time.perf_counter()
    summary = run_job(parts, None, events)
    return {
        "seed": seed,
        "detector": type(parts.detector).__name__,
        "summary": summary,
        "attempts": events.attempts,
        "left": len(parts.world.parts),
        "seconds": time.perf_counter() - started,
    }


def report(runs: list[dict[str, Any]], angles: str) -> str:
    attempts = [a for r in runs for a in r["attempts"]]
    first = [a for a in attempts if a["first"]]
    first_ok = sum(a["status"] == PickStatus.DONE for a in first)
    retries = len(attempts) - len(first)
    errors = np.array([a["angle_error_deg"] for a in attempts if a["angle_error_deg"] is not None])
    left = sum(r["left"] for r in runs)
    lines = [
        f"Simulated cell, parts at {angles} angles, {len(runs)} jobs (seeds "
        f"{runs[0]['seed']}..{runs[-1]['seed']}), detector {runs[0]['detector']}; "
        f"CPU {platform.processor() or platform.machine()}.",
        "",
        "| jobs | picks | first-attempt success | retries | parts left | grasp angle error "
        "median ° | p95 ° | max ° | within 15° % |",
        "|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
        f"| {len(runs)} | {len(attempts)} | {100 * first_ok / max(len(first), 1):.1f} % "
        f"({first_ok}/{len(first)}) | {retries} | {left} | "
        + (
            f"{np.median(errors):.2f} | {np.percentile(errors, 95):.2f} | {errors.max():.2f} "
            f"| {100 * np.mean(errors <= 15):.1f} |"
            if errors.size
            else "n/a | n/a | n/a | n/a |"
        ),
        "",
        f"Targets: >= 200 picks, >= 99.5 % first-attempt success, 0 parts left: "
        f"{len(attempts)} picks, {100 * first_ok / max(len(first), 1):.1f} %, {left} left.",
    ]
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--jobs", type=int, default=17, help="seeded jobs of 12 parts (17: 204)")
    ap.add_argument("--first-seed", type=int, default=1000)
    ap.add_argument("--config", type=Path, default=shipped.config_file(), help="cell config")
    ap.add_argument("--angles", choices=("any", "paper"), default="any")
    ap.add_argument("--detector", choices=("diffddet", "classic"), default=None)
    ap.add_argument("--model", type=Path, default=None, help="another DiffDDet file to try")
    ap.add_argument("--json", type=Path, default=None, help="also write every attempt as JSON")
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.WARNING)
    runs = []
    for seed in range(args.first_seed, args.first_seed + args.jobs):
        runs.append(run(seed, args.config, args.angles, args.detector, args.model))
        r = runs[-1]
        print(
            f"seed {seed}: {len(r['attempts'])} attempts, {r['left']} left, {r['seconds']:.0f} s",
            file=sys.stderr,
            flush=True,
        )
    print(report(runs, args.angles))
    if args.json:
        atomic_write_json(args.json, runs)
    return 0


if __name__ == "__main__":
    sys.exit(main())
