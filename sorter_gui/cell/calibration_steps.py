"""The calibration procedure's blocking steps, run in the session's worker thread.

A point pair is a pixel (clicked, or the detected marker) and the arm's tool position at that
moment. :class:`CalibrationWorker` drives the arm through the arm service, waits for a fresh
camera frame, finds the marker, fits, and reports each result as a signal. It reads what it
needs from a :class:`CalibrationRig` (the session is one).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

from PySide6.QtCore import QObject, Signal, Slot

from sorter_gui.calibration.fit import CalibrationError, fit_planar
from sorter_gui.calibration.mapping import PlanarMapping
from sorter_gui.calibration.marker import MarkerHit, find_marker
from sorter_gui.cell.arm_service import ArmService
from sorter_gui.cell.camera_service import CameraService
from sorter_gui.domain.arm import ArmError, ArmLimits, MoveMode, Pose
from sorter_gui.hardware.camera import Frame


@dataclass(frozen=True)
class PointPair:
    """One calibration point: a pixel and the arm's tool position (mm) seen there."""

    pixel: tuple[float, float]
    arm: tuple[float, float]
    source: str = "click"  # "click", "marker" or "file"
    marker_score: float | None = None


@dataclass(frozen=True)
class MoveCheck:
    """Test mode: where the arm went for a clicked pixel, and where the marker was then seen."""

    pixel: tuple[float, float]
    target: Pose
    seen: tuple[float, float] | None  # the marker's pixel after the move, when visible
    error_px: float | None
    error_mm: float | None


class CalibrationRig(Protocol):
    """What the worker needs: the services it drives and the session's timing settings."""

    camera: CameraService
    arm: ArmService
    show_marker: Callable[[bool], None] | None
    marker_radius_px: float | None
    settle_s: float
    arm_timeout_s: float
    frame_timeout_s: float

    def cancel_requested(self) -> bool: ...


class CalibrationWorker(QObject):
    """Runs in the session's thread: blocking arm calls, frame waits, detection, fitting."""

    pair_ready = Signal(object)  # PointPair
    fit_done = Signal(object, int)  # PlanarFit, generation
    fit_failed = Signal(str, int)
    marker_seen = Signal(object)  # MarkerHit | None
    test_done = Signal(object)  # MoveCheck
    progress = Signal(int, int)  # done, total
    message = Signal(str)
    failed = Signal(str)
    busy = Signal(bool)

    def __init__(self, session: CalibrationRig) -> None:
        super().__init__()
        self._s = session

    # --- helpers (worker thread) ------------------------------------------------------
    def _arm(self, fn: Callable[[Any], Any], label: str, operator: bool = True) -> Any:
        return self._s.arm.call(fn, label, operator=operator).result(self._s.arm_timeout_s)

    def _pose(self) -> Pose:
        return self._arm(lambda arm: arm.pose(), "read arm pose", operator=False)

    def _fresh_frame(self) -> Frame:
        """A frame whose exposure began after now (+ settle time): the one after the first
        frame delivered from then on."""
        after = time.monotonic() + self._s.settle_s
        first = self._s.camera.capture_after(after, self._s.frame_timeout_s)
        return self._s.camera.capture_after(first.timestamp_s + 1e-6, self._s.frame_timeout_s)

    def _detect(self) -> MarkerHit | None:
        frame = self._fresh_frame()
        hit = find_marker(frame.image, self._s.marker_radius_px)
        self.marker_seen.emit(hit)
        return hit

    def _marker(self, visible: bool) -> None:
        if self._s.show_marker is not None:
            self._s.show_marker(visible)

    def _guard(self, label: str, fn: Callable[[], None]) -> None:
        self.busy.emit(True)
        try:
            fn()
        except (ArmError, TimeoutError, RuntimeError, CalibrationError, ValueError) as exc:
            self.failed.emit(f"{label}: {exc}")
        finally:
            self.busy.emit(False)

    # --- slots ------------------------------------------------------------------------
    @Slot()
    def capture(self) -> None:
        """Pair the marker seen now with the arm's position now."""

        def run() -> None:
            self._marker(True)
            pose = self._pose()
            hit = self._detect()
            if hit is None:
                self.message.emit("no marker visible in the frame: click the tool tip instead")
                return
            self.pair_ready.emit(PointPair((hit.u, hit.v), (pose.x, pose.y), "marker", hit.score))

        self._guard("capture", run)

    @Slot(float, float)
    def pair_click(self, u: float, v: float) -> None:
        def run() -> None:
            pose = self._pose()
            self.pair_ready.emit(PointPair((u, v), (pose.x, pose.y), "click"))

        self._guard("add point", run)

    @Slot(object)
    def visit(self, targets: Sequence[Pose]) -> None:
        """Move to each target, wait for a fresh frame, find the marker, pair it."""

        def run() -> None:
            self._marker(True)
            found = 0
            self.progress.emit(0, len(targets))
            for i, target in enumerate(targets):
                # an e-stop between two moves is an error like one during a move
                if self._s.arm.estopped:
                    raise ArmError(f"emergency stop after {i} of {len(targets)} points")
                if self._s.cancel_requested():
                    self.message.emit(f"grid cancelled after {i} of {len(targets)} points")
                    return
                self._arm(lambda arm, t=target: arm.move_to(t, MoveMode.JUMP), "grid move")
                pose = self._pose()
                hit = self._detect()
                if hit is None:
                    self.message.emit(
                        f"point {i + 1}: no marker seen at ({pose.x:.1f}, {pose.y:.1f}) mm"
                    )
                else:
                    found += 1
                    pair = PointPair((hit.u, hit.v), (pose.x, pose.y), "marker", hit.score)
                    self.pair_ready.emit(pair)
                self.progress.emit(i + 1, len(targets))
            self.message.emit(f"grid done: marker found at {found} of {len(targets)} points")

        self._guard("grid", run)

    @Slot(object, int)
    def fit(self, request: dict[str, Any], generation: int) -> None:
        try:
            result = fit_planar(**request)
        except CalibrationError as exc:
            self.fit_failed.emit(str(exc), generation)
            return
        self.fit_done.emit(result, generation)

    @Slot(object)
    def test(self, request: tuple[tuple[float, float], Pose, PlanarMapping]) -> None:
        (u, v), target, mapping = request

        def run() -> None:
            self._marker(True)
            self._arm(lambda arm: arm.move_to(target, MoveMode.JUMP), "test move")
            hit = self._detect()
            seen = None if hit is None else (hit.u, hit.v)
            err_px = err_mm = None
            if hit is not None:
                # How far from the clicked place the tool ended, as the camera sees it.
                err_px = math.hypot(hit.u - u, hit.v - v)
                a, b = mapping.pixel_to_table([[u, v], [hit.u, hit.v]])
                err_mm = float(math.hypot(*(b - a)))
            self.test_done.emit(MoveCheck((u, v), target, seen, err_px, err_mm))

        self._guard("test move", run)


def reachable(limits: ArmLimits, pose: Pose) -> bool:
    try:
        return limits.violation(limits.fit_rotation(pose)) is None
    except ArmError:
        return False
