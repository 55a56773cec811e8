"""The simulated cell for tests and benchmarks: a fast simulated-cell config, and time budgets
derived from the simulated arm's own timing (so waits scale with the simulation, never guessed).
No Qt here, and nothing of :mod:`sorter_gui.cell`."""

from __future__ import annotations

from pathlib import Path
from typing import Literal

from sorter_gui.config import (
    AppConfig,
    ArmConfig,
    CameraConfig,
    DetectorConfig,
    JobConfig,
    SimConfig,
)
from sorter_gui.domain.arm import MoveMode, Pose
from sorter_gui.sim.hostile import settings_from_config


def sim_config(
    records: Path,
    parts: int = 6,
    time_scale: float = 0.05,
    fps: float = 25.0,
    seed: int = 0,
    width: int | None = None,
    height: int | None = None,
    table: Literal["apart", "hostile"] | None = None,
) -> AppConfig:
    """A fast simulated cell with the classical detector; ``table`` unset: ``[sim]``'s default
    (the hostile table), ``"apart"``: the kind one."""
    sim = (
        SimConfig(seed=seed, parts=parts)
        if table is None
        else SimConfig(seed=seed, parts=parts, table=table)
    )
    return AppConfig(
        camera=CameraConfig(backend="sim", fps=fps, width=width, height=height),
        arm=ArmConfig(backend="sim", time_scale=time_scale),
        detector=DetectorConfig(kind="classic"),
        sim=sim,
        job=JobConfig(records=records),
    )


def pick_seconds(arm: object, config: AppConfig) -> float:
    """An upper bound on one pick-and-place of the simulated arm (scaled time): three jumps
    across the whole workspace, two vertical moves, the dwells and the gripper."""
    a = Pose(140.0, -160.0, config.arm.approach_z_mm, -90.0)
    b = Pose(300.0, 160.0, config.arm.approach_z_mm, 90.0)
    down = a.with_z(config.arm.table_z_mm)
    motion = 3 * arm.motion_time(a, b) + 2 * arm.motion_time(a, down, MoveMode.MOVL)  # type: ignore[attr-defined]
    waits = (3 * config.arm.gripper_dwell_s + 3 * arm.gripper_time_s) * arm.time_scale  # type: ignore[attr-defined]
    return motion + waits


def job_budget_s(arm: object, config: AppConfig, parts: int, slack_s: float = 20.0) -> float:
    """How long a whole job may take: every part picked once per allowed round, plus slack for
    detection and planning on a loaded machine; on a table whose jaws take room (the hostile
    one), also every singulation push the job may make (each no longer than a pick)."""
    rounds = 1 + config.job.max_retries
    pushes = config.job.singulation_pushes if settings_from_config(config.sim).fingers else 0
    return (parts * rounds + pushes) * pick_seconds(arm, config) + slack_s
