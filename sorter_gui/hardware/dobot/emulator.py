"""A DOBOT Magician firmware stand-in on a pseudo-terminal.

The emulator opens a pty pair (both ends raw), serves the protocol on the master end and hands
out the slave path, which a client opens with ``serial.Serial(path)`` exactly like a real port.
It keeps a FIFO command queue executed in simulated time (``time_scale`` 0.01 runs motions
100x faster), the current index, pose, alarms (an unreachable target raises one and pauses the
queue until the alarms are cleared), gripper and suction state, and its own log of executed
commands. Faults can be injected into its replies: dropped, corrupted, delayed, stray bytes,
and the port can vanish.
"""

from __future__ import annotations

import contextlib
import logging
import math
import os
import random
import select
import threading
import time
import tty
from collections import deque
from dataclasses import dataclass, field, replace
from types import TracebackType

from sorter_gui.hardware.arm import ArmLimits, GripperState, MoveMode, Pose, wrap_degrees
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
UNREACHABLE_ALARM = 0x11  # planning: inverse kinematics out of range
ROTATION_ALARM = 0x12  # planning: inverse kinematics limit (servo j4)


@dataclass
class Faults:
    """Probabilities (0..1) of faults applied to each reply, and fixed extras."""

    drop_reply: float = 0.0
    corrupt_reply: float = 0.0  # one byte of the reply flipped (bad checksum or broken header)
    stray_bytes: float = 0.0  # a few garbage bytes sent before the reply
    delay_s: float = 0.0  # added before every reply
    delay_jitter_s: float = 0.0  # plus uniform 0..jitter

    def __post_init__(self) -> None:
        for name in ("drop_reply", "corrupt_reply", "stray_bytes"):
            value = getattr(self, name)
            if not 0.0 <= value <= 1.0:
                raise ValueError(f"Faults.{name} must be a probability in [0, 1], got {value}")
        if self.delay_s < 0 or self.delay_jitter_s < 0:
            raise ValueError("Faults.delay_s and delay_jitter_s must be >= 0")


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


class DobotEmulator:
    """Serve the DOBOT protocol on a pty until :meth:`stop`.

    ``with DobotEmulator(time_scale=0.01) as emu: serial.Serial(emu.port)`` ...
    """

    def __init__(
        self,
        *,
        time_scale: float = 1.0,
        limits: ArmLimits = DEFAULT_LIMITS,
        faults: Faults | None = None,
        seed: int = 0,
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
        self.faults = faults or Faults()
        self.queue_capacity = queue_capacity
        self.home_silence_s = home_silence_s
        self.device_name = device_name
        self.serial_number = serial_number
        self.version = version
        self._rng = random.Random(seed)
        self._state = _State(pose=home, home=home)
        self._queue: deque[_Queued] = deque()
        self._cond = threading.Condition()
        self._abort = False
        self._moving: tuple[list[Pose], float, float] | None = None  # path, start, duration
        self._silence = (0.0, 0.0)  # monotonic window in which the firmware is quiet
        self._drop_next: list[int | None] = []  # forced reply drops (None: any command)
        self._lose_next: list[int | None] = []  # requests lost on the way in
        self._executed: list[Executed] = []
        self._received: list[p.Frame] = []
        self._received_at: list[float] = []  # monotonic time each frame was parsed
        self._replies_sent = 0
        self._replies_dropped = 0
        self._max_queue_length = 0
        self._master: int | None = None
        self._slave: int | None = None
        self._port = ""
        self._stopping = threading.Event()
        self._threads: list[threading.Thread] = []
        self._write_lock = threading.Lock()

    # --- lifecycle -----------------------------------------------------------------

    @property
    def port(self) -> str:
        """The slave device path a client opens (``/dev/pts/N``)."""
        if not self._port:
            raise RuntimeError("emulator not started")
        return self._port

    def start(self) -> str:
        master, slave = os.openpty()
        tty.setraw(master)
        tty.setraw(slave)
        self._master, self._slave = master, slave
        self._port = os.ttyname(slave)
        self._stopping.clear()
        self._threads = [
            threading.Thread(target=self._serve, name="dobot-emu-io", daemon=True),
            threading.Thread(target=self._execute, name="dobot-emu-queue", daemon=True),
        ]
        for thread in self._threads:
            thread.start()
        log.info("DOBOT emulator serving on %s (time scale %g)", self._port, self.time_scale)
        return self._port

    def stop(self) -> None:
        self._stopping.set()
        with self._cond:
            self._cond.notify_all()
        for thread in self._threads:
            if thread is not threading.current_thread():
                thread.join(timeout=2.0)
        self._threads = []
        self._close_fds()

    def vanish(self) -> None:
        """Simulate the USB cable being pulled: both pty ends close, the device node goes."""
        log.info("DOBOT emulator on %s vanishes", self._port)
        self.stop()

    def _close_fds(self) -> None:
        with self._write_lock:
            for fd in (self._master, self._slave):
                if fd is not None:
                    with contextlib.suppress(OSError):
                        os.close(fd)
            self._master = self._slave = None

    def __enter__(self) -> DobotEmulator:
        self.start()
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.stop()

    # --- observation and fault injection (thread-safe) -------------------------------

    @property
    def executed(self) -> list[Executed]:
        """The queued commands run so far, in execution order (a copy)."""
        with self._cond:
            return list(self._executed)

    @property
    def received(self) -> list[p.Frame]:
        """Every valid frame the emulator received (a copy)."""
        with self._cond:
            return list(self._received)

    @property
    def received_at(self) -> list[float]:
        """When each frame of :attr:`received` was parsed (``time.monotonic()``)."""
        with self._cond:
            return list(self._received_at)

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

    @property
    def replies_dropped(self) -> int:
        with self._cond:
            return self._replies_dropped

    @property
    def max_queue_length(self) -> int:
        """The most commands that were ever waiting in the queue at once."""
        with self._cond:
            return self._max_queue_length

    def raise_alarm(self, code: int) -> None:
        """Set an alarm as if the firmware had detected a fault (pauses the queue)."""
        with self._cond:
            self._state.alarms.add(code)
            self._cond.notify_all()

    def drop_next_reply(self, cmd: int | None = None, count: int = 1) -> None:
        """Drop the next ``count`` replies to command ``cmd`` (any command when None)."""
        with self._cond:
            self._drop_next.extend([cmd] * count)

    def lose_next_request(self, cmd: int | None = None, count: int = 1) -> None:
        """Lose the next ``count`` requests of command ``cmd`` on the way in (as if corrupted on
        the wire): not applied, not answered."""
        with self._cond:
            self._lose_next.extend([cmd] * count)

    # --- the I/O side ----------------------------------------------------------------

    def _serve(self) -> None:
        parser = p.FrameParser()
        master = self._master
        assert master is not None
        while not self._stopping.is_set():
            quiet_from, quiet_until = self._silence
            now = time.monotonic()
            if quiet_from <= now < quiet_until:  # homing: the firmware reads nothing for a while
                self._stopping.wait(min(quiet_until - now, 0.05))
                continue
            try:
                ready, _, _ = select.select([master], [], [], 0.05)
                if not ready:
                    continue
                data = os.read(master, 4096)
            except OSError:
                return
            if not data:
                return
            for frame in parser.feed(data):
                reply = self._handle(frame)
                if reply is not None:
                    self._send_reply(frame, reply)

    def _send_reply(self, request: p.Frame, reply: p.Frame) -> None:
        f = self.faults
        with self._cond:
            forced = next(
                (i for i, c in enumerate(self._drop_next) if c is None or c == request.cmd), None
            )
            if forced is not None:
                del self._drop_next[forced]
            drop = forced is not None or self._rng.random() < f.drop_reply
            corrupt = self._rng.random() < f.corrupt_reply
            stray = self._rng.random() < f.stray_bytes
            delay = f.delay_s + (self._rng.random() * f.delay_jitter_s if f.delay_jitter_s else 0)
            if drop:
                self._replies_dropped += 1
                return
            data = bytearray(reply.encode())
            if corrupt:
                position = self._rng.randrange(len(data))
                data[position] ^= 1 << self._rng.randrange(8)
            if stray:
                data[:0] = bytes(self._rng.randrange(256) for _ in range(self._rng.randint(1, 6)))
            self._replies_sent += 1
        if delay > 0:
            time.sleep(delay)
        with self._write_lock:
            if self._master is None:
                return
            with contextlib.suppress(OSError):
                os.write(self._master, bytes(data))

    def _handle(self, frame: p.Frame) -> p.Frame | None:
        """Apply one request; return the reply, or None for no reply (unknown or queue full)."""
        with self._cond:
            lost = next(
                (i for i, c in enumerate(self._lose_next) if c is None or c == frame.cmd), None
            )
            if lost is not None:
                del self._lose_next[lost]
                return None
            self._received.append(frame)
            self._received_at.append(time.monotonic())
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
        self._cond.notify_all()
        return p.Frame(frame.cmd, frame.ctrl, p.pack_u64(self._state.next_index))

    # --- the queue side --------------------------------------------------------------

    def _pose_now(self) -> Pose:
        if self._moving is None:
            return self._state.pose
        path, started, duration = self._moving
        fraction = 1.0 if duration <= 0 else (time.monotonic() - started) / duration
        return interpolate(path, fraction)

    def _execute(self) -> None:
        while not self._stopping.is_set():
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
                path, duration, record = result
                self._moving = (path, started, duration)
                self._abort = False
                end = started + duration
                while not self._abort and not self._stopping.is_set():
                    left = end - time.monotonic()
                    if left <= 0:
                        break
                    self._cond.wait(left)
                if self._abort or self._stopping.is_set():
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
