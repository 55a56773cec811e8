"""The arm service: every arm call runs in one thread, in order; the e-stop lane bypasses it.

Commands are typed slots reached through queued signals. ``emergency_stop`` runs in the caller's
thread: it calls the driver's thread-safe ``emergency_stop`` at once and bumps an epoch so every
command queued before it is dropped instead of run.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from concurrent.futures import Future
from dataclasses import dataclass
from typing import Any

from PySide6.QtCore import QObject, QThread, QTimer, Signal, Slot

from sorter_gui.cell.threads import start_worker, stop_thread
from sorter_gui.domain.arm import (
    ArmError,
    ArmRecovery,
    ArmStopped,
    GripperState,
    MoveMode,
    PickParams,
    Pose,
)
from sorter_gui.hardware.arm import Arm

log = logging.getLogger(__name__)

ArmFactory = Callable[[str | None], Arm]


@dataclass(frozen=True)
class ArmRequest:
    """A call to run in the arm thread; its result or exception lands in ``future``."""

    fn: Callable[[Arm], Any]
    future: Future[Any]
    epoch: int
    label: str


class ArmWorker(QObject):
    pose_changed = Signal(object)  # Pose
    alarms_changed = Signal(object)  # tuple[int, ...]
    connected_changed = Signal(bool)
    busy_changed = Signal(bool)
    error = Signal(str)

    def __init__(self, arm: Arm, factory: ArmFactory | None, epoch: Callable[[], int]) -> None:
        super().__init__()
        self.arm = arm
        self._factory = factory
        self._epoch = epoch
        self._timer: QTimer | None = None
        self._last_alarms: tuple[int, ...] | None = None
        self.busy = False  # a call is running in the arm thread (read from any thread)
        self._status_error = ""  # the last status error reported (reported once, not per poll)

    @Slot(float)
    def start_polling(self, interval_s: float) -> None:
        self._timer = QTimer(self)
        self._timer.timeout.connect(self.poll)
        self._timer.start(int(interval_s * 1000))

    @Slot()
    def shutdown(self) -> None:
        if self._timer is not None:
            self._timer.stop()
            self._timer = None
        try:
            self.arm.close()
        except ArmError as exc:
            log.warning("arm close: %s", exc)
        QThread.currentThread().quit()

    @Slot(object)
    def connect_arm(self, port: str | None) -> None:
        try:
            if self._factory is not None and port is not None:
                old = self.arm
                old.close()
                self.arm = self._factory(port)
                self.arm.expect_serial(old.expected_serial, old.expected_by)  # the calibration's
            self.arm.connect()
        except ArmError as exc:
            log.error("arm connect: %s", exc)
            self.error.emit(f"arm connect: {exc}")
            self.connected_changed.emit(False)
            return
        log.info("arm %s connected", self.arm.name)
        self.connected_changed.emit(True)
        self.poll()

    @Slot()
    def disconnect_arm(self) -> None:
        self.arm.close()
        self.connected_changed.emit(False)

    @Slot(object)
    def run_request(self, request: ArmRequest) -> None:
        if not request.future.set_running_or_notify_cancel():
            return
        if request.epoch != self._epoch():
            request.future.set_exception(ArmStopped(f"{request.label}: dropped by emergency stop"))
            return
        self.busy_changed.emit(True)
        self.busy = True
        try:
            result = request.fn(self.arm)
        except BaseException as exc:  # handed to the waiting caller, not swallowed
            if not isinstance(exc, ArmError):
                log.exception("arm call %s failed", request.label)
            request.future.set_exception(exc)
        else:
            request.future.set_result(result)
        finally:
            self.busy = False
            self.busy_changed.emit(False)
            self.poll()

    @Slot()
    def poll(self) -> None:
        if not self.arm.is_connected:
            return
        try:
            self.pose_changed.emit(self.arm.pose())
            alarms = tuple(self.arm.alarms())
        except ArmError as exc:
            if str(exc) != self._status_error:  # a dead link: once, not five times a second
                self._status_error = str(exc)
                log.error("arm status: %s", exc)
                self.error.emit(f"arm status: {exc}")
            return
        self._status_error = ""
        if alarms != self._last_alarms:
            self._last_alarms = alarms
            self.alarms_changed.emit(alarms)


class ArmService(QObject):
    """Owns the arm and its thread. Operator commands need ``control_enabled``; the job's
    calls go through :meth:`call` / :meth:`lane`. ``emergency_stop`` works in every state."""

    pose_changed = Signal(object)
    alarms_changed = Signal(object)
    connected_changed = Signal(bool)
    busy_changed = Signal(bool)
    estop_changed = Signal(bool)
    control_changed = Signal(bool)
    error = Signal(str)

    _fed_pose = Signal(object)
    _request = Signal(object)
    _connect = Signal(object)
    _disconnect = Signal()
    _poll_start = Signal(float)
    _shutdown = Signal()

    def __init__(
        self,
        arm: Arm,
        factory: ArmFactory | None = None,
        poll_interval_s: float = 0.2,
        parent: QObject | None = None,
    ) -> None:
        super().__init__(parent)
        self._arm = arm
        self._factory = factory
        self._poll_interval_s = poll_interval_s
        self._epoch_lock = threading.Lock()
        self._epoch_value = 0
        self._estopped = False
        self._control = False
        self.connected = False
        self.last_pose: Pose | None = None
        self.last_alarms: tuple[int, ...] = ()
        self._worker: ArmWorker | None = None
        self._thread: QThread | None = None

    # --- lifecycle --------------------------------------------------------------------

    def follow(
        self, subscribe: Callable[[Callable[[Pose], None]], None], max_hz: float = 15.0
    ) -> None:
        """Take live poses from the driver while it moves (``subscribe(callback)``; the callback
        runs in the arm thread), at most ``max_hz`` a second; otherwise poses are read between
        commands only."""
        interval = 1.0 / max_hz
        last = [0.0]

        def on_pose(pose: Pose) -> None:
            now = time.monotonic()
            if now - last[0] >= interval:
                last[0] = now
                self._fed_pose.emit(pose)  # queued to this object's (the GUI) thread

        self._fed_pose.connect(self._on_pose)
        subscribe(on_pose)

    def start(self, connect: bool = True) -> None:
        if self._thread is not None:
            return
        worker = ArmWorker(self._arm, self._factory, self._epoch)
        worker.pose_changed.connect(self._on_pose)
        worker.alarms_changed.connect(self._on_alarms)
        worker.connected_changed.connect(self._on_connected)
        worker.busy_changed.connect(self.busy_changed)
        worker.error.connect(self.error)
        self._request.connect(worker.run_request)
        self._connect.connect(worker.connect_arm)
        self._disconnect.connect(worker.disconnect_arm)
        self._poll_start.connect(worker.start_polling)
        self._shutdown.connect(worker.shutdown)
        self._worker = worker
        self._thread = start_worker(worker, "arm")
        self._poll_start.emit(self._poll_interval_s)
        if connect:
            self._connect.emit(None)

    def stop(self, timeout_s: float = 10.0) -> None:
        if self._thread is None:
            return
        self._shutdown.emit()  # runs after what is queued, closes the arm, quits the thread
        if not self._thread.wait(int(timeout_s * 1000)):
            self.emergency_stop()
            stop_thread(self._thread, 2.0)
        self._thread = None

    # --- state ------------------------------------------------------------------------

    def _epoch(self) -> int:
        with self._epoch_lock:
            return self._epoch_value

    @property
    def estopped(self) -> bool:
        return self._estopped

    @property
    def control_enabled(self) -> bool:
        return self._control

    @property
    def busy(self) -> bool:
        """A call (a pick, a jog, a home) is running on the arm now."""
        return self._worker is not None and self._worker.busy

    def set_control_enabled(self, enabled: bool) -> None:
        self._control = bool(enabled)
        self.control_changed.emit(self._control)

    @Slot(object)
    def _on_pose(self, pose: Pose) -> None:
        self.last_pose = pose
        self.pose_changed.emit(pose)

    @Slot(object)
    def _on_alarms(self, alarms: tuple[int, ...]) -> None:
        self.last_alarms = alarms
        self.alarms_changed.emit(alarms)

    @Slot(bool)
    def _on_connected(self, connected: bool) -> None:
        self.connected = connected
        self.connected_changed.emit(connected)

    # --- the e-stop lane ----------------------------------------------------------------

    def emergency_stop(self) -> None:
        """Stop the arm now, from any thread, and drop everything queued before this call."""
        with self._epoch_lock:
            self._epoch_value += 1
        self._estopped = True
        try:
            (self._worker.arm if self._worker else self._arm).emergency_stop()
        except Exception as exc:  # the e-stop button must never take the window down
            log.error("emergency stop: the driver failed: %s", exc)
        log.warning("EMERGENCY STOP")
        self.estop_changed.emit(True)

    def reset_estop(self) -> None:
        """The operator acknowledges the e-stop; alarms are cleared through the queue."""
        self._estopped = False
        self.estop_changed.emit(False)
        self.call(lambda arm: arm.clear_alarms(), "clear alarms", operator=False)

    # --- commands ---------------------------------------------------------------------

    def call(self, fn: Callable[[Arm], Any], label: str, operator: bool = True) -> Future[Any]:
        """Queue ``fn(arm)`` on the arm thread. Operator calls are refused (the future fails)
        unless control is enabled; every call is refused while e-stopped."""
        future: Future[Any] = Future()
        if self._estopped:
            future.set_exception(ArmStopped(f"{label}: emergency stop is active"))
        elif operator and not self._control:
            future.set_exception(ArmError(f"{label}: arm control is not enabled (monitor only)"))
        elif self._thread is None:
            future.set_exception(ArmError(f"{label}: the arm service is not running"))
        else:
            self._request.emit(ArmRequest(fn, future, self._epoch(), label))
            return future
        future.add_done_callback(lambda f: self._report(f, label))
        return future

    def _report(self, future: Future[Any], label: str) -> None:
        exc = future.exception()
        if exc is not None:
            log.warning("%s", exc)

    def connect_arm(self, port: str | None = None) -> None:
        self._connect.emit(port)

    def disconnect_arm(self) -> None:
        self._disconnect.emit()

    def home(self) -> Future[Any]:
        return self.call(lambda arm: arm.home(), "home")

    def jog(self, dx: float, dy: float, dz: float, dr: float) -> Future[Any]:
        def move(arm: Arm) -> None:
            p = arm.pose()
            arm.move_to(Pose(p.x + dx, p.y + dy, p.z + dz, p.r + dr), MoveMode.MOVL)

        return self.call(move, f"jog ({dx:+g}, {dy:+g}, {dz:+g}, {dr:+g})")

    def set_gripper(self, state: GripperState) -> Future[Any]:
        return self.call(lambda arm: arm.set_gripper(state), f"gripper {state.value}")

    def set_speed(self, speed_mm_s: float) -> Future[Any]:
        return self.call(lambda arm: arm.set_speed(speed_mm_s), f"speed {speed_mm_s:g} mm/s")

    def clear_alarms(self) -> Future[Any]:
        return self.call(lambda arm: arm.clear_alarms(), "clear alarms")

    def reconnect(self, operator: bool = True) -> Future[ArmRecovery]:
        """After a link fault: reopen the link and report the arm's state (nothing moves)."""
        return self.call(lambda arm: arm.reconnect(), "reconnect", operator=operator)

    def lane(self, timeout_s: float = 120.0) -> ServiceArmLane:
        return ServiceArmLane(self, timeout_s)


class ServiceArmLane:
    """The job's blocking view of the arm service (see :class:`sorter_gui.cell.job.ArmLane`)."""

    def __init__(self, service: ArmService, timeout_s: float) -> None:
        self._service = service
        self._timeout_s = timeout_s

    def pick_and_place(self, pick: Pose, drop: Pose, params: PickParams) -> None:
        self._service.call(
            lambda arm: arm.pick_and_place(pick, drop, params), "pick", operator=False
        ).result(self._timeout_s)

    def push(self, start: Pose, end: Pose, approach_z_mm: float) -> None:
        self._service.call(
            lambda arm: arm.push(start, end, approach_z_mm), "push", operator=False
        ).result(self._timeout_s)

    def move_clear(self, target: Pose) -> None:
        self._service.call(lambda arm: arm.move_clear(target), "move clear", operator=False).result(
            self._timeout_s
        )

    def pose(self) -> Pose:
        return self._service.call(lambda arm: arm.pose(), "pose", operator=False).result(
            self._timeout_s
        )

    def reconnect(self) -> ArmRecovery:
        return self._service.reconnect(operator=False).result(self._timeout_s)
