"""The DOBOT Magician firmware as the emulator plays it: request handling and the command queue.

``Firmware.handle`` answers one request frame (or returns None for no reply); ``Firmware.run``
executes the queue in simulated time (``time_scale`` 0.01 runs motions 100x faster) until told
to stop. State: current index, pose (interpolated during a motion), parameters, gripper and
suction, alarms (an unreachable target raises one, never executes, and the queue stays paused
until the alarms are cleared) and the log of executed commands. No I/O here.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections import deque
from dataclasses import dataclass, field, replace

from sorter_gui.domain.angles import wrap_degrees
from sorter_gui.domain.arm import ArmLimits, GripperState, MoveMode, Pose
from sorter_gui.hardware.dobot import protocol as p
from sorter_gui.hardware.dobot.motion import MotionParams, interpolate, motion_time_s, waypoints

log = logging.getLogger(__name__)

PTP_MOVE_MODES = {
    p.PtpMode.JUMP_XYZ: MoveMode.JUMP,
    p.PtpMode.MOVJ_XYZ: MoveMode.MOVJ,
    p.PtpMode.MOVL_XYZ: MoveMode.MOVL,
    p.PtpMode.JUMP_MOVL_XYZ: MoveMode.JUMP,
    p.PtpMode.MOVL_INC: MoveMode.MOVL,  # Cartesian increments
    p.PtpMode.MOVJ_XYZ_INC: MoveMode.MOVJ,
}
INCREMENTAL_MODES = frozenset({p.PtpMode.MOVL_INC, p.PtpMode.MOVJ_XYZ_INC})
DEFAULT_HOME = Pose(200.0, 0.0, 50.0, 0.0)
DEFAULT_LIMITS = ArmLimits()
_MOTIONS = frozenset({int(p.Cmd.PTP_CMD), int(p.Cmd.HOME_CMD)})
UNREACHABLE_ALARM = 0x11  # planning: inverse kinematics out of range
ROTATION_ALARM = 0x12  # planning: inverse kinematics limit (servo j4)


@dataclass(frozen=True)
class Executed:
    """One queued command as the emulator ran it."""

    index: int
    cmd: p.Cmd
    status: str  # "done", "aborted" (force stop) or "alarm" (refused, never executed)
    target: Pose | None = None
    mode: int | None = None
    grip: GripperState | None = None
    wait_ms: int | None = None
    started: float = 0.0
    finished: float = 0.0


@dataclass
class _Queued:
    index: int
    frame: p.Frame


@dataclass
class _State:
    pose: Pose = DEFAULT_HOME
    home: Pose = DEFAULT_HOME
    motion: MotionParams = field(default_factory=MotionParams)
    joint_params: tuple[float, ...] = (200.0,) * 4 + (200.0,) * 4
    end_effector: tuple[float, float, float] = (0.0, 0.0, 0.0)
    gripper: GripperState = GripperState.OFF
    suction: tuple[int, int] = (0, 0)
    alarms: set[int] = field(default_factory=set)
    running: bool = False
    next_index: int = 0  # last index handed out
    current_index: int = 0  # last finished queued command


class Firmware:
    """Thread-safe: ``handle`` runs on the I/O thread, ``run`` on the queue thread, the
    properties anywhere."""

    def __init__(
        self,
        *,
        time_scale: float = 1.0,
        limits: ArmLimits = DEFAULT_LIMITS,
        home: Pose = DEFAULT_HOME,
        queue_capacity: int = 32,
        home_silence_s: float = 1.5,
        device_name: str = "Dobot Magician (emulated)",
        serial_number: str = "EMU-0001",
        version: tuple[int, int, int] = (3, 7, 0),
    ) -> None:
        if time_scale <= 0:
            raise ValueError(f"time_scale must be > 0, got {time_scale}")
        self.time_scale = time_scale
        self.limits = limits
        self.queue_capacity = queue_capacity
        self.home_silence_s = home_silence_s
        self.device_name = device_name
        self.serial_number = serial_number
        self.version = version
        self._state = _State(pose=home, home=home)
        self._queue: deque[_Queued] = deque()
        self._cond = threading.Condition()
        self._abort = False
        self._moving: tuple[list[Pose], float, float] | None = None  # path, start, duration
        self._silence = (0.0, 0.0)  # monotonic window in which the firmware is quiet
        self._executed: list[Executed] = []
        self._max_queue_length = 0
        self._max_motions_pending = 0
        self._running: _Queued | None = None  # the queued command executing now

    # --- observation (thread-safe) ---------------------------------------------------

    @property
    def executed(self) -> list[Executed]:
        """The queued commands run so far, in execution order (a copy)."""
        with self._cond:
            return list(self._executed)

    @property
    def pose(self) -> Pose:
        with self._cond:
            return self._pose_now()

    @property
    def gripper(self) -> GripperState:
        with self._cond:
            return self._state.gripper

    @property
    def alarms(self) -> tuple[int, ...]:
        with self._cond:
            return tuple(sorted(self._state.alarms))

    @property
    def current_index(self) -> int:
        with self._cond:
            return self._state.current_index

    @property
    def queue_length(self) -> int:
        with self._cond:
            return len(self._queue)

    @property
    def max_queue_length(self) -> int:
        """The most commands that were ever waiting in the queue at once."""
        with self._cond:
            return self._max_queue_length

    @property
    def max_motions_pending(self) -> int:
        """The most motions (PTP or HOME) ever held at once, the running one included: what a
        client that dies at the worst moment could leave the arm to do."""
        with self._cond:
            return self._max_motions_pending

    @property
    def running(self) -> bool:
        with self._cond:
            return self._state.running

    @property
    def is_moving(self) -> bool:
        with self._cond:
            return self._moving is not None

    @property
    def motion_params(self) -> MotionParams:
        with self._cond:
            return self._state.motion

    def is_quiet(self, now: float) -> float:
        """Seconds the firmware stays quiet from ``now`` (homing), 0 when it listens."""
        quiet_from, quiet_until = self._silence
        return quiet_until - now if quiet_from <= now < quiet_until else 0.0

    def raise_alarm(self, code: int, *, stop_motion: bool = True) -> None:
        """Set an alarm as if the firmware had detected a fault: the queue pauses and, with
        ``stop_motion``, the running motion stops where it is."""
        with self._cond:
            self._state.alarms.add(code)
            if stop_motion and self._moving is not None:
                self._abort = True
            self._cond.notify_all()

    def wake(self) -> None:
        with self._cond:
            self._cond.notify_all()

    # --- requests --------------------------------------------------------------------

    def handle(self, frame: p.Frame) -> p.Frame | None:
        """Apply one request; return the reply, or None for no reply (unknown or queue full)."""
        with self._cond:
            try:
                cmd = p.Cmd(frame.cmd)
            except ValueError:
                log.warning("emulator: unknown command id %d ignored", frame.cmd)
                return None
            if frame.ctrl & 0x02:
                return self._enqueue(cmd, frame)
            if frame.ctrl & 0x01:
                return self._set(cmd, frame)
            return self._get(cmd, frame)

    def _get(self, cmd: p.Cmd, frame: p.Frame) -> p.Frame | None:
        s = self._state
        m = s.motion
        data: bytes
        if cmd is p.Cmd.DEVICE_SN:
            data = p.pack_string(self.serial_number)
        elif cmd is p.Cmd.DEVICE_NAME:
            data = p.pack_string(self.device_name)
        elif cmd is p.Cmd.DEVICE_VERSION:
            data = bytes(self.version)
        elif cmd is p.Cmd.POSE:
            pose = self._pose_now()
            j1 = wrap_degrees(_degrees_atan2(pose.y, pose.x))
            data = p.pack_pose(pose.x, pose.y, pose.z, pose.r, (j1, 0.0, 0.0, pose.r - j1))
        elif cmd is p.Cmd.ALARMS:
            data = p.pack_alarms(s.alarms)
        elif cmd is p.Cmd.HOME_PARAMS:
            data = p.pack_floats(s.home.x, s.home.y, s.home.z, s.home.r)
        elif cmd is p.Cmd.END_EFFECTOR_PARAMS:
            data = p.pack_floats(*s.end_effector)
        elif cmd is p.Cmd.GRIPPER:
            data = bytes(
                (int(s.gripper is not GripperState.OFF), int(s.gripper is GripperState.CLOSED))
            )
        elif cmd is p.Cmd.SUCTION_CUP:
            data = bytes(s.suction)
        elif cmd is p.Cmd.PTP_JOINT_PARAMS:
            data = p.pack_floats(*s.joint_params)
        elif cmd is p.Cmd.PTP_COORDINATE_PARAMS:
            data = p.pack_floats(m.xyz_velocity, m.r_velocity, m.xyz_acceleration, m.r_acceleration)
        elif cmd is p.Cmd.PTP_JUMP_PARAMS:
            data = p.pack_floats(m.jump_height, m.z_limit)
        elif cmd is p.Cmd.PTP_COMMON_PARAMS:
            data = p.pack_floats(m.velocity_ratio, m.acceleration_ratio)
        elif cmd is p.Cmd.QUEUE_CURRENT_INDEX:
            data = p.pack_u64(s.current_index)
        elif cmd is p.Cmd.QUEUE_LEFT_SPACE:
            data = p.pack_u32(self.queue_capacity - len(self._queue))
        else:
            log.warning("emulator: get of %s not supported", cmd.name)
            return None
        return p.Frame(frame.cmd, frame.ctrl, data)

    def _set(self, cmd: p.Cmd, frame: p.Frame) -> p.Frame | None:
        s = self._state
        params = frame.params
        try:
            if cmd is p.Cmd.ALARMS:
                s.alarms.clear()
            elif cmd is p.Cmd.HOME_PARAMS:
                s.home = Pose(*p.unpack_floats(params, 4, "SetHOMEParams"))
            elif cmd is p.Cmd.END_EFFECTOR_PARAMS:
                s.end_effector = p.unpack_floats(params, 3, "SetEndEffectorParams")  # type: ignore[assignment]
            elif cmd is p.Cmd.GRIPPER:
                s.gripper = _gripper_state(params)
            elif cmd is p.Cmd.SUCTION_CUP:
                s.suction = (params[0], params[1]) if len(params) >= 2 else (0, 0)
            elif cmd is p.Cmd.PTP_JOINT_PARAMS:
                s.joint_params = p.unpack_floats(params, 8, "SetPTPJointParams")
            elif cmd is p.Cmd.PTP_COORDINATE_PARAMS:
                xv, rv, xa, ra = p.unpack_floats(params, 4, "SetPTPCoordinateParams")
                s.motion = replace(
                    s.motion, xyz_velocity=xv, r_velocity=rv, xyz_acceleration=xa, r_acceleration=ra
                )
            elif cmd is p.Cmd.PTP_JUMP_PARAMS:
                h, zl = p.unpack_floats(params, 2, "SetPTPJumpParams")
                s.motion = replace(s.motion, jump_height=h, z_limit=zl)
            elif cmd is p.Cmd.PTP_COMMON_PARAMS:
                vr, ar = p.unpack_floats(params, 2, "SetPTPCommonParams")
                s.motion = replace(s.motion, velocity_ratio=vr, acceleration_ratio=ar)
            elif cmd is p.Cmd.QUEUE_START:
                s.running = True
            elif cmd is p.Cmd.QUEUE_STOP:
                s.running = False  # pauses after the current command
            elif cmd is p.Cmd.QUEUE_FORCE_STOP:
                s.running = False
                self._abort = self._moving is not None
            elif cmd is p.Cmd.QUEUE_CLEAR:
                self._queue.clear()
            else:
                log.warning("emulator: immediate set of %s not supported", cmd.name)
                return None
        except p.ProtocolError as exc:
            log.warning("emulator: %s", exc)
            return None
        self._cond.notify_all()
        return p.Frame(frame.cmd, frame.ctrl)

    def _enqueue(self, cmd: p.Cmd, frame: p.Frame) -> p.Frame | None:
        if cmd not in (
            p.Cmd.PTP_CMD,
            p.Cmd.GRIPPER,
            p.Cmd.SUCTION_CUP,
            p.Cmd.WAIT_CMD,
            p.Cmd.HOME_CMD,
        ):
            log.warning("emulator: queued %s not supported", cmd.name)
            return None
        if len(self._queue) >= self.queue_capacity:
            log.warning("emulator: queue full, %s dropped", cmd.name)
            return None
        self._state.next_index += 1
        self._queue.append(_Queued(self._state.next_index, frame))
        self._max_queue_length = max(self._max_queue_length, len(self._queue))
        running = self._running is not None and self._running.frame.cmd in _MOTIONS
        motions = sum(q.frame.cmd in _MOTIONS for q in self._queue) + running
        self._max_motions_pending = max(self._max_motions_pending, motions)
        self._cond.notify_all()
        return p.Frame(frame.cmd, frame.ctrl, p.pack_u64(self._state.next_index))

    # --- the queue side --------------------------------------------------------------

    def _pose_now(self) -> Pose:
        if self._moving is None:
            return self._state.pose
        path, started, duration = self._moving
        fraction = 1.0 if duration <= 0 else (time.monotonic() - started) / duration
        return interpolate(path, fraction)

    def run(self, stopping: threading.Event) -> None:
        """Execute the queue until ``stopping`` is set (call :meth:`wake` after setting it)."""
        while not stopping.is_set():
            with self._cond:
                s = self._state
                if not (s.running and self._queue and not s.alarms):
                    self._cond.wait(0.1)
                    continue
                item = self._queue.popleft()
                started = time.monotonic()
                result = self._start(item, started)
                if isinstance(result, Executed):  # instantaneous or refused
                    self._finish(result)
                    continue
                self._running = item
                path, duration, record = result
                self._moving = (path, started, duration)
                self._abort = False
                end = started + duration
                while not self._abort and not stopping.is_set():
                    left = end - time.monotonic()
                    if left <= 0:
                        break
                    self._cond.wait(left)
                self._running = None
                if self._abort or stopping.is_set():
                    s.pose = self._pose_now()
                    self._moving = None
                    self._abort = False
                    self._executed.append(
                        replace(record, status="aborted", finished=time.monotonic())
                    )
                    self._cond.notify_all()
                    continue
                self._moving = None
                s.pose = path[-1]
                self._finish(replace(record, finished=time.monotonic()))

    def _finish(self, record: Executed) -> None:
        self._executed.append(record)
        if record.status == "done":
            self._state.current_index = record.index
        self._cond.notify_all()

    def _start(self, item: _Queued, now: float) -> Executed | tuple[list[Pose], float, Executed]:
        """Begin one queued command: either it completes at once (an Executed record) or it is
        a motion (path, scaled duration, the record to log when it ends)."""
        s = self._state
        cmd, params = p.Cmd(item.frame.cmd), item.frame.params
        base = Executed(item.index, cmd, "done", started=now, finished=now)
        try:
            if cmd is p.Cmd.GRIPPER:
                s.gripper = _gripper_state(params)
                return replace(base, grip=s.gripper)
            if cmd is p.Cmd.SUCTION_CUP:
                s.suction = (params[0], params[1]) if len(params) >= 2 else (0, 0)
                return base
            if cmd is p.Cmd.WAIT_CMD:
                ms = p.unpack_u32(params, "SetWAITCmd")
                path = [s.pose, s.pose]
                return path, ms / 1000.0 * self.time_scale, replace(base, wait_ms=ms)
            if cmd is p.Cmd.HOME_CMD:
                duration = motion_time_s(s.pose, s.home, MoveMode.MOVJ, s.motion) + 1.0
                scaled = duration * self.time_scale
                # the firmware goes quiet (reads and answers nothing) near the end of homing
                quiet = min(self.home_silence_s * self.time_scale, scaled)
                self._silence = (now + scaled - quiet, now + scaled)
                return [s.pose, s.home], scaled, replace(base, target=s.home)
            mode_id, x, y, z, r = p.unpack_ptp(params)
        except (p.ProtocolError, IndexError, ValueError) as exc:
            log.warning("emulator: bad queued command %s: %s", item.frame, exc)
            s.alarms.add(0x01)
            return replace(base, status="alarm")
        target = Pose(x, y, z, r)
        if mode_id in INCREMENTAL_MODES:
            here = s.pose
            target = Pose(here.x + x, here.y + y, here.z + z, wrap_degrees(here.r + r))
        mode = PTP_MOVE_MODES.get(p.PtpMode(mode_id)) if mode_id in PTP_MOVE_MODES else None
        problem = self.limits.violation(target)
        if mode is None or problem is not None:
            code = ROTATION_ALARM if problem and "rotation" in problem else UNREACHABLE_ALARM
            s.alarms.add(0x01 if mode is None else code)
            log.info("emulator: alarm on %s: %s", target, problem or f"PTP mode {mode_id}")
            return replace(base, status="alarm", target=target, mode=mode_id)
        path = waypoints(s.pose, target, mode, s.motion)
        duration = motion_time_s(s.pose, target, mode, s.motion) * self.time_scale
        return path, duration, replace(base, target=target, mode=mode_id)


def _gripper_state(params: bytes) -> GripperState:
    if len(params) < 2:
        raise p.ProtocolError(f"SetEndEffectorGripper: expected 2 bytes, got {len(params)}")
    if not params[0]:
        return GripperState.OFF
    return GripperState.CLOSED if params[1] else GripperState.OPEN


def _degrees_atan2(y: float, x: float) -> float:
    return math.degrees(math.atan2(y, x))
