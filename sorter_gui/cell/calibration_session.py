"""The calibration workflow at cell level: collect point pairs, drive the arm, fit, save.

:class:`CalibrationSession` lives in the GUI thread and is what the calibration dialog talks to.
Everything that blocks (arm moves through :class:`ArmService`, waiting for a fresh camera frame
from :class:`CameraService`, marker detection, the fit) runs in one worker thread, in order;
results come back as signals. A point pair is a pixel (clicked, or the detected marker) and the
arm's tool position at that moment. The arm is driven as an operator would drive it, so arm
control has to be enabled, and the emergency stop drops whatever the session queued.

Typical use (the dialog does this)::

    session = CalibrationSession.for_cell(services)   # or CalibrationSession(camera, arm, ...)
    session.visit_grid(3, 3)     # the arm visits 9 places, the marker is found in each frame
    session.add_click(u, v)      # or: pair a clicked pixel with where the arm is now
    session.test_pixel(u, v)     # test mode: move the arm above a pixel through the fit
    session.save("cal.json")     # the calibration file (sorter-calibrate check/apply read it)
"""

from __future__ import annotations

import dataclasses
import logging
import math
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from PySide6.QtCore import QObject, QThread, Signal, Slot

from sorter_gui.calibration.fit import (
    DEFAULT_RANSAC_THRESHOLD_MM,
    MIN_POINTS,
    CalibrationError,
    PlanarFit,
    fit_planar,
)
from sorter_gui.calibration.lens import LensCalibrationError, LensModel, load_lens
from sorter_gui.calibration.mapping import PlanarMapping
from sorter_gui.calibration.marker import MarkerHit, find_marker
from sorter_gui.calibration.store import (
    ArmIdentity,
    CalibrationFileError,
    CameraIdentity,
    load_calibration,
    make_calibration,
    save_calibration,
)
from sorter_gui.cell.arm_service import ArmService
from sorter_gui.cell.backends import setup_identity
from sorter_gui.cell.camera_service import CameraService
from sorter_gui.cell.threads import start_worker, stop_thread
from sorter_gui.domain.arm import ArmError, ArmLimits, MoveMode, Pose
from sorter_gui.hardware.backend import DrawsToolMarker, camera_backend
from sorter_gui.hardware.camera import Frame

log = logging.getLogger(__name__)

# Where the arm goes for a grid before any fit exists (mm, arm frame): in front of the base,
# inside a DOBOT Magician's reach, where a camera over the table normally looks.
DEFAULT_GRID_REGION_MM = (170.0, -70.0, 275.0, 70.0)
SAME_PLACE_MM = 0.5  # a new point this close to an old one is the same place again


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

    def __init__(self, session: CalibrationSession) -> None:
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


class CalibrationSession(QObject):
    """The calibration workflow; lives in the GUI thread. See the module docstring."""

    points_changed = Signal()
    fit_changed = Signal(object)  # PlanarFit | None
    fit_error = Signal(str)  # why there is no fit ("" when there is one)
    marker_seen = Signal(object)  # MarkerHit | None, the latest detection
    test_done = Signal(object)  # MoveCheck
    progress = Signal(int, int)
    message = Signal(str)
    error = Signal(str)
    busy_changed = Signal(bool)
    saved = Signal(str)
    loaded = Signal(str)
    mapping_ready = Signal(object)  # PlanarMapping the engineer chose to use for sorting

    _do_capture = Signal()
    _do_click = Signal(float, float)
    _do_visit = Signal(object)
    _do_fit = Signal(object, int)
    _do_test = Signal(object)

    def __init__(
        self,
        camera: CameraService,
        arm: ArmService,
        *,
        camera_identity: CameraIdentity | None = None,
        arm_identity: ArmIdentity | None = None,
        show_marker: Callable[[bool], None] | None = None,
        marker_radius_px: float | None = None,
        model: str = "homography",
        ransac_threshold_mm: float = DEFAULT_RANSAC_THRESHOLD_MM,
        gripper_offset_deg: float = 0.0,
        lens: LensModel | None = None,
        limits: ArmLimits | None = None,
        touch_z_mm: float = -45.0,
        hover_z_mm: float = -20.0,
        grid_region_mm: tuple[float, float, float, float] = DEFAULT_GRID_REGION_MM,
        settle_s: float = 0.0,
        arm_timeout_s: float = 60.0,
        frame_timeout_s: float = 5.0,
        parent: QObject | None = None,
    ) -> None:
        super().__init__(parent)
        self.camera = camera
        self.arm = arm
        self.camera_identity = camera_identity or CameraIdentity(name=camera.camera.name)
        self.arm_identity = arm_identity or ArmIdentity()
        self.show_marker = show_marker
        self.marker_radius_px = marker_radius_px
        self.model = model
        self.ransac_threshold_mm = ransac_threshold_mm
        self.gripper_offset_deg = gripper_offset_deg
        self.lens = lens
        self.limits = limits or ArmLimits()
        self.touch_z_mm = touch_z_mm
        self.hover_z_mm = hover_z_mm
        self.grid_region_mm = grid_region_mm
        self.settle_s = settle_s
        self.arm_timeout_s = arm_timeout_s
        self.frame_timeout_s = frame_timeout_s
        self.points: list[PointPair] = []
        self.fit: PlanarFit | None = None
        self.fit_problem = ""
        self.last_marker: MarkerHit | None = None
        self.last_test: MoveCheck | None = None
        self.busy = False
        self.on_close: list[Callable[[], None]] = []
        self._cancel = threading.Event()
        self._generation = 0
        self._worker: CalibrationWorker | None = None
        self._thread: QThread | None = None

    @classmethod
    def for_cell(cls, services: Any, parent: QObject | None = None) -> CalibrationSession:
        """A session for a running cell (:class:`sorter_gui.cell.services.CellServices`):
        identities from the config and camera, the sim's marker switch and marker size, and
        "use for sorting" hands the mapping to the sorting job."""
        parts = services.parts
        config = parts.config
        camera_id, arm_id = setup_identity(config, parts.camera, parts.arm)
        world = parts.world
        show = None
        radius = None
        if world is not None:

            def show(visible: bool) -> None:
                world.tool_marker_visible = visible

            if isinstance(parts.camera, DrawsToolMarker):
                radius = parts.camera.tool_marker_radius_px()
        session = cls(
            services.camera,
            services.arm,
            camera_identity=camera_id,
            arm_identity=arm_id,
            show_marker=show,
            marker_radius_px=radius,
            gripper_offset_deg=config.calibration.angle_offset_deg,
            limits=parts.arm.limits,
            touch_z_mm=config.arm.table_z_mm + 5.0,
            hover_z_mm=config.arm.approach_z_mm,
            settle_s=camera_backend(config.camera.backend).settle_s,
            parent=parent,
        )

        def use(mapping: PlanarMapping) -> None:
            if services.job.running:
                session.error.emit(
                    "a sorting job is running: the new calibration applies to the next one"
                )
            parts.mapping = mapping
            services.job.settings = dataclasses.replace(services.job.settings, mapping=mapping)
            log.info("the sorting job now uses the new calibration")

        session.mapping_ready.connect(use)
        return session

    # --- thread -----------------------------------------------------------------------
    def start(self) -> None:
        if self._thread is not None:
            return
        worker = CalibrationWorker(self)
        worker.pair_ready.connect(self._on_pair)
        worker.fit_done.connect(self._on_fit)
        worker.fit_failed.connect(self._on_fit_failed)
        worker.marker_seen.connect(self._on_marker)
        worker.test_done.connect(self._on_test)
        worker.progress.connect(self.progress)
        worker.message.connect(self._on_message)
        worker.failed.connect(self._on_failed)
        worker.busy.connect(self._on_busy)
        self._do_capture.connect(worker.capture)
        self._do_click.connect(worker.pair_click)
        self._do_visit.connect(worker.visit)
        self._do_fit.connect(worker.fit)
        self._do_test.connect(worker.test)
        self._worker = worker
        self._thread = start_worker(worker, "calibration")

    def stop(self, timeout_s: float = 10.0) -> None:
        """Cancel what is running, hide the sim marker and end the thread (cooperatively)."""
        if self._thread is None:
            return
        self._cancel.set()
        stop_thread(self._thread, timeout_s)
        self._thread = None
        self._worker = None
        self._cancel.clear()
        if self.show_marker is not None:
            self.show_marker(False)
        self._on_busy(False)

    def close(self) -> None:
        self.stop()
        for fn in self.on_close:
            fn()

    @property
    def running(self) -> bool:
        return self._thread is not None

    def _image_size(self) -> tuple[int, int] | None:
        """The camera's resolution: from its identity, else from the newest frame (which then
        completes the identity written into the calibration file)."""
        cam = self.camera_identity
        if cam.width and cam.height:
            return cam.width, cam.height
        frame = self.camera.latest.latest()
        if frame is None:
            return None
        self.camera_identity = cam.model_copy(update={"width": frame.width, "height": frame.height})
        return frame.width, frame.height

    def cancel_requested(self) -> bool:
        return self._cancel.is_set()

    def cancel(self) -> None:
        """Stop a grid visit after the current point."""
        self._cancel.set()

    def emergency_stop(self) -> None:
        self._cancel.set()
        self.arm.emergency_stop()

    # --- collecting points ------------------------------------------------------------
    def capture(self) -> None:
        """Find the marker in a fresh frame and pair it with the arm's current position."""
        self._begin()
        self._do_capture.emit()

    def add_click(self, u: float, v: float) -> None:
        """Pair a clicked pixel (the tool tip in the live view) with the arm's position now."""
        if not (math.isfinite(u) and math.isfinite(v)):
            self.error.emit(f"clicked pixel ({u}, {v}) is not a finite number")
            return
        self._begin()
        self._do_click.emit(float(u), float(v))

    def grid_targets(self, cols: int = 3, rows: int = 3) -> list[Pose]:
        """Arm positions for a grid: over the camera's view (inset 10 %) when there is a fit,
        else over ``grid_region_mm``; unreachable ones are left out."""
        if cols < 2 or rows < 2:
            raise ValueError(f"a grid needs at least 2 x 2 points, got {cols} x {rows}")
        size = self._image_size()
        if self.fit is not None and size is not None:
            w, h = size
            uu, vv = np.meshgrid(
                np.linspace(0.1 * w, 0.9 * w, cols), np.linspace(0.1 * h, 0.9 * h, rows)
            )
            xy = self.fit.mapping.pixel_to_table(np.column_stack([uu.ravel(), vv.ravel()]))
        else:
            x0, y0, x1, y1 = self.grid_region_mm
            xx, yy = np.meshgrid(np.linspace(x0, x1, cols), np.linspace(y0, y1, rows))
            xy = np.column_stack([xx.ravel(), yy.ravel()])
        poses = [Pose(float(x), float(y), self.touch_z_mm, 0.0) for x, y in xy]
        return [self.limits.fit_rotation(p) for p in poses if _reachable(self.limits, p)]

    def visit_grid(self, cols: int = 3, rows: int = 3) -> None:
        try:
            targets = self.grid_targets(cols, rows)
        except ValueError as exc:
            self.error.emit(str(exc))
            return
        if not targets:
            self.error.emit("no grid point is within the arm's reach")
            return
        if self._refused("grid"):
            return
        self._begin()
        self._do_visit.emit(targets)

    def remove_point(self, index: int) -> None:
        if 0 <= index < len(self.points):
            del self.points[index]
            self._points_changed()

    def clear(self) -> None:
        self.points.clear()
        self._points_changed()

    def set_model(self, model: str, ransac_threshold_mm: float | None = None) -> None:
        self.model = model
        if ransac_threshold_mm is not None:
            self.ransac_threshold_mm = ransac_threshold_mm
        self.refit()

    def jog(self, dx: float = 0.0, dy: float = 0.0, dz: float = 0.0, dr: float = 0.0) -> None:
        """Jog the arm (through the arm service; failures come back as ``error``)."""
        if self._refused("jog"):
            return
        future = self.arm.jog(dx, dy, dz, dr)
        future.add_done_callback(self._report_future)

    def _report_future(self, future: Any) -> None:
        exc = future.exception()
        if exc is not None:
            self.error.emit(str(exc))  # queued to the GUI thread by Qt

    # --- fitting ----------------------------------------------------------------------
    def refit(self) -> None:
        """Fit the current points in the worker; ``fit_changed`` follows."""
        self._generation += 1
        size = self._image_size()
        need = MIN_POINTS.get(self.model, 4)
        if len(self.points) < need:
            self.fit = None
            self.fit_problem = (
                f"{len(self.points)} points: a {self.model} needs at least {need} (9 recommended)"
            )
            self.fit_error.emit(self.fit_problem)
            self.fit_changed.emit(None)
            return
        self.start()
        request = {
            "pixels": np.array([p.pixel for p in self.points]),
            "arm": np.array([p.arm for p in self.points]),
            "model": self.model,
            "ransac_threshold_mm": self.ransac_threshold_mm,
            "lens": self.lens,
            "gripper_offset_deg": self.gripper_offset_deg,
            "image_size": size,
        }
        self._do_fit.emit(request, self._generation)

    @Slot(object, int)
    def _on_fit(self, fit: PlanarFit, generation: int) -> None:
        if generation != self._generation:
            return  # points changed since: a newer fit is on its way
        self.fit = fit
        self.fit_problem = ""
        self.fit_error.emit("")
        self.fit_changed.emit(fit)

    @Slot(str, int)
    def _on_fit_failed(self, message: str, generation: int) -> None:
        if generation != self._generation:
            return
        self.fit = None
        self.fit_problem = message
        self.fit_error.emit(message)
        self.fit_changed.emit(None)

    # --- test mode --------------------------------------------------------------------
    def test_pixel(self, u: float, v: float) -> None:
        """Move the arm (at hover height) above the table point the fit gives for (u, v)."""
        if self.fit is None:
            self.error.emit("test mode needs a calibration: collect points first")
            return
        x, y = self.fit.mapping.pixel_to_table([[u, v]])[0]
        target = Pose(float(x), float(y), self.hover_z_mm, 0.0)
        if not _reachable(self.limits, target):
            self.error.emit(
                f"pixel ({u:.0f}, {v:.0f}) is at ({x:.1f}, {y:.1f}) mm: out of reach "
                f"({self.limits.violation(target)})"
            )
            return
        target = self.limits.fit_rotation(target)
        if self._refused("test move"):
            return
        self._begin()
        self._do_test.emit(((float(u), float(v)), target, self.fit.mapping))

    # --- files ------------------------------------------------------------------------
    def save(self, path: str | Path) -> bool:
        if self.fit is None:
            self.error.emit(f"nothing to save: {self.fit_problem or 'no fit yet'}")
            return False
        self._image_size()
        try:
            cal = make_calibration(self.fit, self.camera_identity, self.arm_identity)
            save_calibration(path, cal)
        except OSError as exc:
            self.error.emit(f"{path}: cannot write: {exc}")
            return False
        self.saved.emit(str(path))
        self.message.emit(f"saved {path}")
        return True

    def load(self, path: str | Path) -> bool:
        """Load a calibration file made with this camera and arm (points, model, fit)."""
        self._image_size()
        try:
            cal = load_calibration(path, camera=self.camera_identity, arm=self.arm_identity)
        except CalibrationFileError as exc:
            self.error.emit(str(exc))
            return False
        fit = cal.fit
        self.points = [
            PointPair((float(p[0]), float(p[1])), (float(a[0]), float(a[1])), "file")
            for p, a in zip(fit.pixels, fit.arm, strict=True)
        ]
        self.model = fit.model
        self.ransac_threshold_mm = fit.ransac_threshold_mm
        self.gripper_offset_deg = fit.mapping.gripper_offset_deg
        self.lens = fit.mapping.lens
        self._generation += 1
        self.fit = fit
        self.fit_problem = ""
        self.points_changed.emit()
        self.fit_error.emit("")
        self.fit_changed.emit(fit)
        self.loaded.emit(str(path))
        self.message.emit(f"loaded {path}")
        return True

    def load_lens(self, path: str | Path | None) -> bool:
        """Correct lens distortion with a model from ``sorter-calibrate lens`` (None: none)."""
        if path is None:
            self.lens = None
        else:
            try:
                lens = load_lens(path)
            except LensCalibrationError as exc:
                self.error.emit(str(exc))
                return False
            size = self._image_size()
            if size is not None and lens.image_size != size:
                self.error.emit(
                    f"{path}: lens model is for {lens.image_size[0]}x{lens.image_size[1]} "
                    f"images, the camera gives {size[0]}x{size[1]}"
                )
                return False
            self.lens = lens
            self.message.emit(f"lens correction from {path}")
        self.refit()
        return True

    def use_for_sorting(self) -> bool:
        if self.fit is None:
            self.error.emit(f"no calibration to use: {self.fit_problem or 'no fit yet'}")
            return False
        self.mapping_ready.emit(self.fit.mapping)
        self.message.emit("the sorting job will use this calibration")
        return True

    # --- worker results (GUI thread) --------------------------------------------------
    def _begin(self) -> None:
        self._cancel.clear()
        self.start()

    def _arm_refusal(self, what: str) -> str | None:
        """Why the arm cannot be driven now (checked here, before anything is queued)."""
        if self.arm.estopped:
            return f"{what}: the emergency stop is active (reset it first)"
        if not self.arm.control_enabled:
            return f"{what}: arm control is not enabled (monitor only): enable it in the arm panel"
        return None

    def _refused(self, what: str) -> bool:
        problem = self._arm_refusal(what)
        if problem is not None:
            self.error.emit(problem)
        return problem is not None

    def _points_changed(self) -> None:
        self.points_changed.emit()
        self.refit()

    @Slot(object)
    def _on_pair(self, pair: PointPair) -> None:
        for i, other in enumerate(self.points):
            if math.dist(other.arm, pair.arm) < SAME_PLACE_MM:
                self.error.emit(
                    f"the arm is where point {i + 1} was ({pair.arm[0]:.1f}, {pair.arm[1]:.1f}) "
                    "mm: move it first (or remove that point to redo it)"
                )
                return
        self.points.append(pair)
        self._points_changed()

    @Slot(object)
    def _on_marker(self, hit: MarkerHit | None) -> None:
        self.last_marker = hit
        self.marker_seen.emit(hit)

    @Slot(object)
    def _on_test(self, result: MoveCheck) -> None:
        self.last_test = result
        self.test_done.emit(result)
        if result.error_px is not None:
            self.message.emit(
                f"test: marker seen {result.error_px:.2f} px ({result.error_mm:.2f} mm) "
                "from the clicked pixel"
            )
        else:
            self.message.emit("test: arm moved; no marker visible to measure the error")

    @Slot(str)
    def _on_message(self, text: str) -> None:
        log.info("calibration: %s", text)
        self.message.emit(text)

    @Slot(str)
    def _on_failed(self, text: str) -> None:
        log.warning("calibration: %s", text)
        self.error.emit(text)

    @Slot(bool)
    def _on_busy(self, busy: bool) -> None:
        if busy != self.busy:
            self.busy = busy
            self.busy_changed.emit(busy)


def _reachable(limits: ArmLimits, pose: Pose) -> bool:
    try:
        return limits.violation(limits.fit_rotation(pose)) is None
    except ArmError:
        return False
