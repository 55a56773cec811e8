"""A bumped camera on the hostile simulated table: is it noticed before a pick goes astray?

Two parts, both on the real code path (``build_cell`` from the shipped config with ``[sim]
table = "hostile"``, the job's own drift check ``calibration.drift.measure_drift`` with the
cell's fiducials and tolerance):

- frames: seeded hostile tables (random surface, drifting light, flicker, glints, heaps,
  strangers), each rendered by the simulated camera at several moments of the light with the
  arm's shadow somewhere over the table, once as calibrated and once bumped by ``--bump-px`` in
  a random direction: false alarms on the clean frames, bumps noticed, the shift's error, ms.
- jobs: seeded sorting jobs (``SortJob`` as ``sorter-job`` builds it, the arm's clock sped up,
  ``on_drift = "accept"``) whose camera is bumped once ``--bump-at-pick`` grasps were tried.
  Each look the job takes is scored against the sim's truth: the camera's true shift then,
  whether the check tripped, and how far the mapping the job used for that look puts each
  detection from where it truly is (mm: the calibration's share of a pick's error, the
  detector's left out). Noticed before the next pick: the first look after the bump tripped
  the check (the job pauses or corrects before any pick from a look). ``--baseline`` runs each
  job again with the check off (its tolerance out of reach: the marks are still never picked).

    .venv/bin/python benchmarks/drift.py [--trials 20] [--first-seed 3000] [--bump-px 2]
        [--also-bump-px 25] [--parts 12] [--frames 6] [--baseline] [--json OUT]

The tolerance (``calibration.drift_tolerance_px``, 1 px) was set from clean frames of seeds
2000-2009 during development; the default seeds here (3000 on) were not looked at to choose it.
"""

from __future__ import annotations

import argparse
import logging
import math
import os
import platform
import statistics
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from sorter_gui import shipped
from sorter_gui.calibration.drift import fiducial_pixels, fiducial_radii_px, measure_drift
from sorter_gui.calibration.fiducials import blank_fiducials
from sorter_gui.calibration.mapping import PlanarMapping
from sorter_gui.cell.backends import CellParts, build_cell, force_sim
from sorter_gui.cell.job import SortJob
from sorter_gui.cell.job_cli import DirectArm, direct_capture, headless, run_interruptibly
from sorter_gui.cell.planner_service import plan_function
from sorter_gui.config import load_app_config
from sorter_gui.domain.arm import Pose
from sorter_gui.fileio import atomic_write_json

TIME_SCALE = 0.02


def cell(seed: int, args: argparse.Namespace, bump_px: float) -> CellParts:
    config = force_sim(load_app_config(args.config))
    sim = {"seed": seed, "parts": args.parts, "table": "hostile", "strangers": args.strangers}
    if bump_px:
        sim |= {"bump_px": bump_px, "bump_at_pick": args.bump_at_pick}
    config = config.model_copy(
        update={
            "sim": config.sim.model_copy(update=sim),
            "arm": config.arm.model_copy(update={"time_scale": TIME_SCALE}),
            "detector": config.detector.model_copy(update={"kind": args.detector}),
            "job": config.job.model_copy(update={"on_drift": "accept"}),
        }
    )
    return build_cell(config)


def true_mapping(parts: CellParts) -> PlanarMapping:
    """The simulated camera's exact mapping as it is now (bumped or not)."""
    exact = parts.camera.mapping()  # type: ignore[attr-defined]
    dx, dy = parts.world.camera_shift_px()  # type: ignore[union-attr]
    shift = np.array([[1.0, 0.0, dx], [0.0, 1.0, dy], [0.0, 0.0, 1.0]])
    return PlanarMapping(exact.pixel_to_table_h @ np.linalg.inv(shift), lens=exact.lens)


# --- frames ---------------------------------------------------------------------------------
def frame_trials(seed: int, args: argparse.Namespace) -> list[dict[str, Any]]:
    parts = cell(seed, args, 0.0)
    camera, world = parts.camera, parts.world
    settings = parts.job_settings().drift
    assert settings is not None, "the simulated cell has fiducials"
    mapping = parts.mapping
    centres = fiducial_pixels(mapping, settings.fiducials_mm)
    radii = fiducial_radii_px(mapping, centres, settings.radius_mm)
    rng = np.random.default_rng(seed)
    out = []
    for i in range(args.frames):
        snap = world.snapshot()  # type: ignore[union-attr]
        tool = Pose(float(rng.uniform(150, 295)), float(rng.uniform(-90, 85)), -20.0)
        snap = replace(snap, clock=int(rng.integers(0, 40)), tool=tool)
        turn = float(rng.uniform(0, 2 * math.pi))
        bump = (args.bump_px * math.cos(turn), args.bump_px * math.sin(turn))
        for shift in ((0.0, 0.0), bump):
            image = camera.render(replace(snap, shift_px=shift), 1000 * seed + i)  # type: ignore[attr-defined]
            reading = measure_drift(image, mapping, settings)
            t0 = time.perf_counter()
            blank_fiducials(image, centres, radii)  # what the detector is given
            blank_ms = 1000 * (time.perf_counter() - t0)
            out.append(
                {
                    "seed": seed,
                    "bumped": shift != (0.0, 0.0),
                    "sure": reading.sure,
                    "moved": reading.moved,
                    "shift_px": reading.shift_px,
                    "error_px": math.dist(reading.offset_px, shift),
                    "ms": 1000 * reading.seconds,
                    "blank_ms": blank_ms,
                }
            )
    return out


# --- jobs -------------------------------------------------------------------------------------
def job_trial(seed: int, args: argparse.Namespace, bump_px: float, check: bool) -> dict[str, Any]:
    parts = cell(seed, args, bump_px)
    looks: list[dict[str, Any]] = []
    job: SortJob | None = None

    def detect(image: np.ndarray):  # type: ignore[no-untyped-def]
        found = parts.detector.detect(image)
        assert job is not None
        used, truth = job.drift.mapping, true_mapping(parts)
        centres = np.array([d.center for d in found]).reshape(-1, 2)
        off = np.linalg.norm(used.pixel_to_table(centres) - truth.pixel_to_table(centres), axis=1)
        looks.append(
            {
                "true_shift_px": math.hypot(*parts.world.camera_shift_px()),  # type: ignore[union-attr]
                "calibration_error_mm": float(off.max()) if len(off) else 0.0,
            }
        )
        return found

    class Checks:
        def drift_checked(self, frame, reading) -> None:  # type: ignore[no-untyped-def]
            shift = math.hypot(*parts.world.camera_shift_px())  # type: ignore[union-attr]
            checks.append((shift, reading.moved or not reading.sure))

    checks: list[tuple[float, bool]] = []  # each check: the true shift, whether it tripped
    settings = headless(parts.job_settings())
    if not check:  # the marks still kept from the picks; only the shift is never noticed
        settings = replace(settings, drift=replace(settings.drift, tolerance_px=1e9))
    listener = Checks()  # held here: the job's signals hold a listener's methods weakly
    parts.camera.open()
    parts.arm.connect()
    started = time.perf_counter()
    try:
        job = SortJob(
            settings,
            capture=direct_capture(parts.camera),
            detect=detect,
            plan_fn=plan_function(parts.config.planner),
            arm=DirectArm(parts.arm),
            listener=listener,
        )
        summary = run_interruptibly(job, parts.arm)
    finally:
        parts.arm.close()
        parts.camera.close()
    bumped = [look for look in looks if look["true_shift_px"] > 0]
    after = [trip for shift, trip in checks if shift > 0]
    return {
        "seed": seed,
        "bump_px": bump_px,
        "check": check,
        "state": summary["state"],
        "looks": len(looks),
        "bumped_looks": len(bumped),
        "bumped_before_a_look": bool(after),
        "noticed_first": bool(after) and after[0],
        "false_alarms": sum(1 for shift, trip in checks if shift == 0 and trip),
        "clean_looks": sum(1 for shift, _ in checks if shift == 0),
        "worst_after_bump_mm": max((look["calibration_error_mm"] for look in bumped), default=0.0),
        "astray": parts.world.sim_truth()["grasps"]["astray"],  # type: ignore[union-attr]
        "drift": summary["drift"],
        "seconds": time.perf_counter() - started,
    }


# --- report -----------------------------------------------------------------------------------
def frames_table(frames: list[dict[str, Any]], args: argparse.Namespace) -> list[str]:
    clean = [f for f in frames if not f["bumped"]]
    bumped = [f for f in frames if f["bumped"]]
    ms = sorted(f["ms"] for f in frames)
    blank = sorted(f["blank_ms"] for f in frames)
    return [
        "| frames | clean: false alarms | clean: not checked | clean: largest shift seen | "
        f"bumped {args.bump_px:g} px: noticed | shift error (median / worst) | check ms "
        "(median / p95) | marks painted over, ms (median) |",
        "|---:|---:|---:|---:|---:|---:|---:|---:|",
        f"| {len(frames)} | {sum(f['moved'] for f in clean)} / {len(clean)} | "
        f"{sum(not f['sure'] for f in clean)} | {max(f['shift_px'] for f in clean):.2f} px | "
        f"{sum(f['moved'] for f in bumped)} / {len(bumped)} | "
        f"{statistics.median(f['error_px'] for f in bumped):.2f} / "
        f"{max(f['error_px'] for f in bumped):.2f} px | "
        f"{statistics.median(ms):.1f} / {float(np.percentile(ms, 95)):.1f} | "
        f"{statistics.median(blank):.1f} |",
    ]


def jobs_table(jobs: list[dict[str, Any]]) -> list[str]:
    lines = [
        "| bump | check | jobs | noticed at the first look after the bump (jobs bumped before "
        "a look) | false alarms "
        "(clean looks) | worst calibration error after the bump | looks > 3 mm off | "
        "sim grasps > 3 mm off (any cause) | check ms in the job (median) | s / job |",
        "|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    keys = sorted({(j["bump_px"], j["check"]) for j in jobs}, key=lambda k: (k[0], not k[1]))
    for bump, check in keys:
        runs = [j for j in jobs if (j["bump_px"], j["check"]) == (bump, check)]
        tested = [j for j in runs if j["bumped_before_a_look"]]
        noticed = f"{sum(j['noticed_first'] for j in tested)} / {len(tested)}" if check else "-"
        alarms = (
            f"{sum(j['false_alarms'] for j in runs)} / {sum(j['clean_looks'] for j in runs)}"
            if check
            else "-"
        )
        worst = max(j["worst_after_bump_mm"] for j in runs)
        off = sum(j["worst_after_bump_mm"] > 3.0 for j in runs)
        lines.append(
            f"| {bump:g} px | {'on' if check else 'off'} | {len(runs)} | {noticed} | {alarms} | "
            f"{worst:.2f} mm | {off} | {sum(j['astray'] for j in runs)} | "
            f"{statistics.median(j['drift']['ms_median'] for j in runs):.1f} | "
            f"{statistics.mean(j['seconds'] for j in runs):.1f} |"
        )
    return lines


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=20, help="seeded jobs per bump")
    ap.add_argument("--first-seed", type=int, default=3000)
    ap.add_argument("--bump-px", type=float, default=2.0, help="the camera's bump (pixels)")
    ap.add_argument("--also-bump-px", type=float, default=None, help="a second, larger bump")
    ap.add_argument("--bump-at-pick", type=int, default=1, help="after so many grasps tried")
    ap.add_argument("--parts", type=int, default=12)
    ap.add_argument("--strangers", type=int, default=3)
    ap.add_argument("--frames", type=int, default=6, help="clean + bumped frames per table")
    ap.add_argument("--detector", choices=("classic", "diffddet"), default="diffddet")
    ap.add_argument("--baseline", action="store_true", help="each job again, the check off")
    ap.add_argument("--config", type=Path, default=shipped.config_file(), help="cell config")
    ap.add_argument("--json", type=Path, default=None, help="also write every trial")
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.ERROR)
    seeds = range(args.first_seed, args.first_seed + args.trials)
    frames = [f for seed in seeds for f in frame_trials(seed, args)]
    print(f"frames done, load {os.getloadavg()[0]:.1f}", file=sys.stderr, flush=True)
    bumps = [args.bump_px] + ([args.also_bump_px] if args.also_bump_px else [])
    jobs = []
    for bump in bumps:
        for seed in seeds:
            for check in (True, False) if args.baseline else (True,):
                j = job_trial(seed, args, bump, check)
                jobs.append(j)
                print(
                    f"seed {seed} bump {bump:g} check {check}: bumped before a look "
                    f"{j['bumped_before_a_look']}, noticed {j['noticed_first']}, "
                    f"worst {j['worst_after_bump_mm']:.2f} mm, {j['seconds']:.0f} s",
                    file=sys.stderr,
                    flush=True,
                )
    load = os.getloadavg()
    lines = [
        f"Bumped camera on hostile simulated tables: seeds {seeds[0]}..{seeds[-1]}, "
        f"{args.parts} parts and {args.strangers} strangers, detector {args.detector}, bump "
        f"after {args.bump_at_pick} grasps; "
        f"CPU {platform.processor() or platform.machine()}, "
        f"load {load[0]:.1f} / {load[1]:.1f} (1 / 5 min).",
        "",
        *frames_table(frames, args),
        "",
        *jobs_table(jobs),
        "",
        "Target (issue 20): a bump of >= 2 px noticed before the next pick in 20 of 20 trials; "
        "no pick more than 3 mm off because of it.",
    ]
    print("\n".join(lines))
    if args.json:
        atomic_write_json(args.json, {"frames": frames, "jobs": jobs})
    return 0


if __name__ == "__main__":
    sys.exit(main())
