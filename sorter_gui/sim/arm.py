"""``SimArm``: an :class:`Arm` that moves the shared world's tool with DOBOT-like timing.

Motions follow a trapezoidal speed profile per straight segment (``speed_mm_s``,
``acceleration_mm_s2``); a JUMP lifts by ``jump_height_mm`` above the higher end, travels, and
descends; the tool rotation runs at ``rotation_speed_deg_s`` alongside. Every duration is
multiplied by ``time_scale`` (0.01 runs a test 100x faster). The tool pose in the world is
updated along the way, so the camera shows the arm moving. ``emergency_stop`` from any thread
ends the current motion or wait at once (a ``threading.Event``, never a sleep).

Closing the jaws picks the part under them only within ``position_tolerance_mm`` of its centre,
within ``angle_tolerance_deg`` of across its axis (mod 180) and at table height; otherwise the
part stays (nudged a little when the jaws touched it).

Faults for tests and demos: :meth:`SimArm.raise_alarm` (the running motion stops, like the
DOBOT's) and :meth:`SimArm.drop_link` (the motion in progress finishes, every later call raises
:class:`ArmLinkError` until :meth:`SimArm.reconnect`). The simulated arm has a fixed serial
number (``serial``), so a calibration file can be bound to it like to a real arm.
"""

from __future__ import annotations

import itertools
import logging
import math
import threading
import time
from collections.abc import Callable

from sorter_gui.domain.angles import wrap_degrees
from sorter_gui.domain.arm import (
    ArmAlarm,
    ArmError,
    ArmInfo,
    ArmLimits,
    ArmLinkError,
    ArmRecovery,
    ArmStopped,
    GripperState,
    MoveMode,
    PickParams,
    Pose,
)
from sorter_gui.hardware.arm import Arm
from sorter_gui.sim.world import GraspResult, SimWorld

_DEFAULT_PICK = PickParams()

log = logging.getLogger(__name__)

_DEFAULT_LIMITS = ArmLimits()
DEFAULT_HOME = Pose(200.0, -150.0, 30.0, 0.0)  # beside the camera's view, out of the picture
SIM_SERIAL = "SIM-ARM-0001"


def segment_time(distance: float, speed: float, acceleration: float) -> float:
    """Duration of a straight segment with a trapezoidal (or triangular) speed profile."""
    if distance <= 0:
        return 0.0
    if distance >= speed * speed / acceleration:
        return distance / speed + speed / acceleration
    return 2.0 * math.sqrt(distance / acceleration)


def profile_distance(length: float, speed: float, acceleration: float, t: float) -> float:
    """Distance covered after ``t`` seconds of a trapezoidal profile over ``length``."""
    if length <= 0:
        return 0.0
    if length >= speed * speed / acceleration:
        ramp = speed / acceleration
        total = length / speed + ramp
    else:
        ramp = math.sqrt(length / acceleration)
        total = 2 * ramp
        speed = acceleration * ramp
    t = min(max(t, 0.0), total)
    if t < ramp:
        return 0.5 * acceleration * t * t
    if t > total - ramp:
        return length - 0.5 * acceleration * (total - t) ** 2
    return 0.5 * acceleration * ramp * ramp + speed * (t - ramp)


def _along(points: list[Pose], legs: list[float], s: float, j4: float) -> Pose:
    """The pose ``s`` mm along the polyline with the wrist servo at ``j4`` degrees."""
    for p, q, leg in zip(points, points[1:], legs, strict=False):
        if s <= leg or q is points[-1]:
            f = 0.0 if leg <= 0 else min(s / leg, 1.0)
            x, y = p.x + (q.x - p.x) * f, p.y + (q.y - p.y) * f
            r = wrap_degrees(j4 + math.degrees(math.atan2(y, x)))
            return Pose(x, y, p.z + (q.z - p.z) * f, r)
        s -= leg
    return points[-1]


class SimArm(Arm):
    """The simulated DOBOT. Blocking calls from one thread; ``emergency_stop``, ``stop``,
    ``pose`` and ``alarms`` from any thread."""

    name = "sim-arm"

    def __init__(
        self,
        world: SimWorld,
        limits: ArmLimits = _DEFAULT_LIMITS,
        speed_mm_s: float = 200.0,
        time_scale: float = 1.0,
        *,
        acceleration_mm_s2: float = 200.0,
        jump_height_mm: float = 20.0,
        rotation_speed_deg_s: float = 200.0,
        gripper_time_s: float = 0.15,
        position_tolerance_mm: float = 3.0,
        angle_tolerance_deg: float = 15.0,
        z_tolerance_mm: float = 2.0,
        home_pose: Pose = DEFAULT_HOME,
        update_interval_s: float = 1 / 60,
        on_pose: Callable[[Pose], None] | None = None,
        serial: str = SIM_SERIAL,
    ) -> None:
        for label, value in (
            ("speed_mm_s", speed_mm_s),
            ("acceleration_mm_s2", acceleration_mm_s2),
            ("time_scale", time_scale),
            ("rotation_speed_deg_s", rotation_speed_deg_s),
        ):
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"SimArm: {label} must be a positive number, got {value!r}")
        limits.check(home_pose)
        self.world = world
        self.limits = limits
        self.speed_mm_s = float(speed_mm_s)
        self.acceleration_mm_s2 = float(acceleration_mm_s2)
        self.time_scale = float(time_scale)
        self.jump_height_mm = float(jump_height_mm)
        self.rotation_speed_deg_s = float(rotation_speed_deg_s)
        self.gripper_time_s = float(gripper_time_s)
        self.position_tolerance_mm = float(position_tolerance_mm)
        self.angle_tolerance_deg = float(angle_tolerance_deg)
        self.z_tolerance_mm = float(z_tolerance_mm)
        self.home_pose = home_pose
        self.update_interval_s = float(update_interval_s)
        self._on_pose = on_pose
        self._connected = False
        self._estop = threading.Event()
        self._estops = 0  # e-stops so far; a pick cycle notes it so none between its steps is lost
        self._cycle_estops: int | None = None
        self._stop_after = threading.Event()
        self._alarms: tuple[int, ...] = ()
        self._lock = threading.Lock()
        self.serial = serial
        self._link_down = False
        self._in_cycle = False
        self._op_finished = True  # the last operation ran to its end
        self.last_grasp: GraspResult | None = None
        self.moves = 0

    # --- connection -------------------------------------------------------------------
    def connect(self) -> None:
        self._check_identity(self.identity(), "(simulated)")
        self._connected = True
        self._link_down = False
        log.info("simulated arm connected (time scale %g)", self.time_scale)

    def identity(self) -> ArmInfo:
        return ArmInfo("simulated DOBOT", self.serial, "sim")

    def drop_link(self) -> None:
        """Simulate the link dropping: what runs now finishes, every later call raises
        :class:`ArmLinkError` until :meth:`reconnect`."""
        self._link_down = True
        log.warning("simulated arm: link dropped")

    def reconnect(self) -> ArmRecovery:
        self._check_identity(self.identity(), "(simulated)")
        self._connected = True
        self._link_down = False
        with self._lock:
            alarms = self._alarms
        recovery = ArmRecovery(
            pose=self.world.tool_pose,
            alarms=alarms,
            queue_running=False,
            operation_finished=self._op_finished,
            gripper=self.world.gripper,
            serial=self.serial,
        )
        log.info("simulated arm reconnected: %s", recovery.describe())
        return recovery

    def _link_up(self) -> None:
        if self._link_down:
            raise ArmLinkError("simulated arm: the link is down (call reconnect())")

    def close(self) -> None:
        self._estop.set()
        self._connected = False

    @property
    def is_connected(self) -> bool:
        return self._connected

    def _ready(self) -> None:
        if not self._connected:
            raise ArmError("simulated arm is not connected (call connect() first)")
        self._link_up()
        with self._lock:
            alarms = self._alarms
        if alarms:
            raise ArmAlarm(f"arm has active alarms {alarms}; clear them first", alarms)

    # --- motion -----------------------------------------------------------------------
    def home(self) -> None:
        self.move_to(self.home_pose, MoveMode.JUMP)

    def jump_top_z(self, start: Pose, target: Pose) -> float:
        return min(max(start.z, target.z) + self.jump_height_mm, self.limits.max_z_mm)

    def _waypoints(self, start: Pose, target: Pose, mode: MoveMode) -> list[Pose]:
        if mode != MoveMode.JUMP:
            return [start, target]
        top = self.jump_top_z(start, target)
        return [start, start.with_z(top), target.with_z(top), target]

    def _duration(self, points: list[Pose]) -> tuple[float, float]:
        """(path length mm, unscaled seconds) of a move through ``points``."""
        length = sum(p.distance_to(q) for p, q in itertools.pairwise(points))
        turn = abs(self.limits.j4_of(points[-1]) - self.limits.j4_of(points[0]))
        seconds = max(
            segment_time(length, self.speed_mm_s, self.acceleration_mm_s2),
            turn / self.rotation_speed_deg_s,
        )
        return length, seconds

    def move_to(self, target: Pose, mode: MoveMode = MoveMode.JUMP) -> None:
        start = self.world.tool_pose
        self.check_move(start, target, mode)  # before anything moves, even when not connected
        self._ready()
        points = self._waypoints(start, target, mode)
        self._arm_estop()
        self._stop_after.clear()
        self.moves += 1
        with self._operation():
            self._follow(points)
        self._check_stop_after()

    def _operation(self) -> _Operation:
        return _Operation(self)

    def _follow(self, points: list[Pose]) -> None:
        """Move along the polyline with one trapezoidal speed profile (a JUMP's corners are
        blended, as the DOBOT's are); the rotation runs alongside."""
        length, seconds = self._duration(points)
        natural = segment_time(length, self.speed_mm_s, self.acceleration_mm_s2)
        duration = seconds * self.time_scale
        legs = [p.distance_to(q) for p, q in itertools.pairwise(points)]
        start, end = points[0], points[-1]
        # the wrist servo (j4 = r - base angle) turns linearly, as the DOBOT's does, so it never
        # leaves its range on the way
        j4_start, j4_end = self.limits.j4_of(start), self.limits.j4_of(end)
        t0 = time.monotonic()
        while True:
            elapsed = time.monotonic() - t0
            f = 1.0 if duration <= 0 else min(elapsed / duration, 1.0)
            if f >= 1.0:
                self._set_pose(end)
                return
            # time on the speed profile (stretched when the rotation takes longer)
            s = profile_distance(length, self.speed_mm_s, self.acceleration_mm_s2, f * natural)
            progress = s / length if length else f
            self._set_pose(_along(points, legs, s, j4_start + (j4_end - j4_start) * progress))
            if self._estop.wait(min(self.update_interval_s, duration - elapsed)):
                raise ArmStopped(
                    f"emergency stop: motion to {end} aborted at {self.world.tool_pose}"
                )
            with self._lock:
                alarms = self._alarms
            if alarms:  # the controller stops the motion where it is
                raise ArmAlarm(
                    f"arm alarm {alarms}: motion to {end} stopped at {self.world.tool_pose}",
                    alarms,
                )

    def _set_pose(self, pose: Pose) -> None:
        self.world.set_tool_pose(pose)
        if self._on_pose is not None:
            self._on_pose(pose)

    def _arm_estop(self) -> None:
        """Re-arm the e-stop event for the next command; within a pick cycle, an e-stop that
        came between two of its steps still stops it."""
        self._estop.clear()
        if self._cycle_estops is not None and self._cycle_estops != self._estops:
            raise ArmStopped("emergency stop during the pick cycle")

    def pick_and_place(self, pick: Pose, drop: Pose, params: PickParams = _DEFAULT_PICK) -> None:
        self._cycle_estops = self._estops
        try:
            with self._operation():
                self._in_cycle = True
                super().pick_and_place(pick, drop, params)
        finally:
            self._in_cycle = False
            self._cycle_estops = None

    def _wait(self, seconds: float, what: str) -> None:
        if seconds > 0 and self._estop.wait(seconds * self.time_scale):
            raise ArmStopped(f"emergency stop during {what}")

    def _check_stop_after(self) -> None:
        if self._stop_after.is_set():
            self._stop_after.clear()
            raise ArmStopped("stopped after the current motion")

    def dwell(self, seconds: float) -> None:
        if seconds < 0 or not math.isfinite(seconds):
            raise ValueError(f"dwell: seconds must be >= 0, got {seconds!r}")
        self._ready()
        self._arm_estop()
        with self._operation():
            self._wait(seconds, f"a {seconds:g} s wait")
        self._check_stop_after()

    def set_gripper(self, state: GripperState) -> None:
        self._ready()
        state = GripperState(state)
        self._arm_estop()
        with self._operation():
            self._grip(state)
        self._check_stop_after()

    def _grip(self, state: GripperState) -> None:
        if state == GripperState.CLOSED:
            self._wait(self.gripper_time_s, "closing the gripper")
            if self.world.gripper != GripperState.CLOSED:
                self.last_grasp = self.world.close_gripper(
                    self.position_tolerance_mm, self.angle_tolerance_deg, self.z_tolerance_mm
                )
                log.info("gripper closed: %s", self.last_grasp.reason)
        elif state == GripperState.OPEN:
            released = self.world.open_gripper()
            if released is not None:
                log.info("released %s onto %s", released[0].id, released[1])
            self._wait(self.gripper_time_s, "opening the gripper")
        else:
            self.world.relax_gripper()

    # --- state ------------------------------------------------------------------------
    def pose(self) -> Pose:
        self._link_up()
        return self.world.tool_pose

    def alarms(self) -> tuple[int, ...]:
        self._link_up()
        with self._lock:
            return self._alarms

    def clear_alarms(self) -> None:
        self._link_up()
        with self._lock:
            self._alarms = ()

    def raise_alarm(self, code: int) -> None:
        """Simulate a controller alarm (for tests and the GUI demo)."""
        with self._lock:
            self._alarms = (*self._alarms, int(code))

    def stop(self) -> None:
        self._stop_after.set()

    def emergency_stop(self) -> None:
        self._estops += 1
        self._estop.set()
        log.warning("simulated arm: emergency stop")

    def set_speed(self, speed_mm_s: float, acceleration_mm_s2: float | None = None) -> None:
        if not (math.isfinite(speed_mm_s) and speed_mm_s > 0):
            raise ValueError(f"set_speed: speed_mm_s must be > 0, got {speed_mm_s!r}")
        if acceleration_mm_s2 is not None and not (
            math.isfinite(acceleration_mm_s2) and acceleration_mm_s2 > 0
        ):
            raise ValueError(
                f"set_speed: acceleration_mm_s2 must be > 0, got {acceleration_mm_s2!r}"
            )
        self.speed_mm_s = float(speed_mm_s)
        if acceleration_mm_s2 is not None:
            self.acceleration_mm_s2 = float(acceleration_mm_s2)

    def motion_time(self, a: Pose, b: Pose, mode: MoveMode = MoveMode.JUMP) -> float:
        """Seconds (scaled) the move a → b takes, for deriving test timeouts."""
        return self._duration(self._waypoints(a, b, mode))[1] * self.time_scale


class _Operation:
    """Marks one operation (a move, a wait, a gripper change, a whole pick cycle) as finished
    only when it ran to its end, for :meth:`SimArm.reconnect`'s report."""

    def __init__(self, arm: SimArm) -> None:
        self._arm = arm
        self._outer = not arm._in_cycle

    def __enter__(self) -> None:
        if self._outer:
            self._arm._op_finished = False

    def __exit__(self, exc_type: object, exc: object, tb: object) -> None:
        if self._outer and exc_type is None:
            self._arm._op_finished = True
