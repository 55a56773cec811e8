"""For tests and benchmarks of the cell: a fast simulated-cell config, and time budgets derived
from the simulated arm's own timing (so waits scale with the simulation, never guessed)."""

from __future__ import annotations

import sqlite3
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from sorter_gui.config import (
    AppConfig,
    ArmConfig,
    CameraConfig,
    DetectorConfig,
    JobConfig,
    SimConfig,
)
from sorter_gui.domain.arm import MoveMode, Pose
from sorter_gui.hardware.camera import Camera, CameraDisconnected, Frame


def sim_config(
    records: Path,
    parts: int = 6,
    time_scale: float = 0.05,
    fps: float = 25.0,
    seed: int = 0,
    width: int | None = None,
    height: int | None = None,
) -> AppConfig:
    return AppConfig(
        camera=CameraConfig(backend="sim", fps=fps, width=width, height=height),
        arm=ArmConfig(backend="sim", time_scale=time_scale),
        detector=DetectorConfig(kind="classic"),
        sim=SimConfig(seed=seed, parts=parts),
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
    detection and planning on a loaded machine."""
    rounds = 1 + config.job.max_retries
    return parts * rounds * pick_seconds(arm, config) + slack_s


class UnpluggableCamera(Camera):
    """A real camera with a fault injector for tests and the soak benchmark: after
    :meth:`unplug`, grabs raise :class:`CameraDisconnected` (as a pulled cable does) for the
    given seconds, then frames come again. Everything else is the wrapped camera's."""

    def __init__(self, camera: Camera) -> None:
        self.camera = camera
        self.name = camera.name
        self._back_at = 0.0
        self._lock = threading.Lock()
        self.unplugs = 0

    def unplug(self, seconds: float) -> None:
        with self._lock:
            self._back_at = time.monotonic() + seconds
            self.unplugs += 1

    @property
    def unplugged(self) -> bool:
        with self._lock:
            return time.monotonic() < self._back_at

    def open(self) -> None:
        self.camera.open()

    def close(self) -> None:
        self.camera.close()

    @property
    def is_open(self) -> bool:
        return self.camera.is_open

    def grab(self, timeout_s: float = 1.0) -> Frame:
        if self.unplugged:
            time.sleep(min(timeout_s, 0.05))  # a grab on a gone device fails after a moment
            raise CameraDisconnected(f"{self.name} unplugged (fault injected)")
        return self.camera.grab(timeout_s)

    def info(self) -> dict[str, Any]:
        return self.camera.info()

    def __getattr__(self, name: str) -> Any:  # mapping(), geometry … of the simulated camera
        return getattr(self.camera, name)


@contextmanager
def records_locked(path: Path) -> Iterator[sqlite3.Connection]:
    """Hold the write lock of a records file from another connection while the block runs (as
    a database tool in the middle of a long write does)."""
    conn = sqlite3.connect(path, isolation_level=None)
    conn.execute("BEGIN IMMEDIATE")
    try:
        yield conn
    finally:
        conn.execute("ROLLBACK")
        conn.close()
