"""The connection half of the DOBOT Magician backend: the serial link and its command queue,
the arm's identity, the startup sequence, recovery after a link fault, immediate reads and
parameter sets, and the stops (the emergency stop goes straight to the wire). The queued
commands (motions, gripper changes, dwells) are added by
:class:`~sorter_gui.hardware.dobot.client.DobotMagician`.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Self

from sorter_gui.domain.arm import (
    ArmError,
    ArmIdentityError,
    ArmInfo,
    ArmLimits,
    ArmLinkError,
    ArmRecovery,
    GripperState,
    Pose,
)
from sorter_gui.hardware.arm import Arm
from sorter_gui.hardware.dobot import protocol as p
from sorter_gui.hardware.dobot.command_queue import CommandQueue
from sorter_gui.hardware.dobot.link import NoReply, SerialLink, auto_detect_port
from sorter_gui.hardware.dobot.motion import MotionParams

log = logging.getLogger(__name__)

DEFAULT_LIMITS = ArmLimits()
DEFAULT_HOME = Pose(200.0, 0.0, 50.0, 0.0)
FORCE_STOP_AND_CLEAR = (
    p.queue_control(p.Cmd.QUEUE_FORCE_STOP).encode() + p.queue_control(p.Cmd.QUEUE_CLEAR).encode()
)


@dataclass(frozen=True)
class DeviceInfo:
    name: str
    serial_number: str
    version: tuple[int, ...]

    def as_arm_info(self) -> ArmInfo:
        return ArmInfo(self.name, self.serial_number, ".".join(map(str, self.version)))


class DobotConnection(Arm):
    """The connection half of :class:`~sorter_gui.hardware.dobot.client.DobotMagician`: the
    serial link and its command queue, the arm's identity, startup and recovery, immediate reads
    and sets, and the stops.

    Parameters
    ----------
    port:
        Serial device; ``None`` finds the arm by its USB VID/PID.
    time_scale:
        How fast the arm's clock runs relative to ours: only the emulator runs faster (e.g.
        0.01); it scales the wait timeouts, nothing is sent differently.
    request_timeout_s, retries:
        Per-request reply timeout and the number of retries of reads and immediate sets.
    max_outstanding:
        Bound on queued commands sent but not yet finished (the firmware queue holds ~32).
    motion_horizon:
        1 (default): a motion is sent only when everything before it has finished, so no
        motion after the running one can start if this process dies. None: the whole pick
        cycle is queued at once (only ``max_outstanding`` bounds it; for the benchmark).
    link_lost_s, stall_s:
        No valid reply for ``link_lost_s`` while waiting is an :class:`ArmLinkError`; an index
        stuck with the arm still for ``stall_s`` beyond the running command's time is a queue
        stopped from elsewhere (:class:`ArmStopped`).
    program:
        The name written in the port's lock file (default: this process's program name).
    settle_s:
        Extra time watched after a lost queued ack before deciding it was never enqueued.
    clear_on_connect:
        Run the full startup (clear alarms and queue, start execution, set parameters). Off for
        tools that only read the state (``sorter-arm pose``/``alarms``).
    pump_off_on_close:
        Switch the gripper pump off in :meth:`close` (off for ``sorter-arm grip close``).
    """

    def __init__(
        self,
        port: str | None = None,
        *,
        limits: ArmLimits = DEFAULT_LIMITS,
        speed_mm_s: float = 200.0,
        acceleration_mm_s2: float = 200.0,
        jump_height_mm: float = 20.0,
        z_limit_mm: float = 100.0,
        home_pose: Pose = DEFAULT_HOME,
        time_scale: float = 1.0,
        request_timeout_s: float = 0.3,
        retries: int = 2,
        max_outstanding: int = 16,
        poll_interval_s: float = 0.01,
        settle_s: float = 0.5,
        clear_on_connect: bool = True,
        pump_off_on_close: bool = True,
        motion_horizon: int | None = 1,
        link_lost_s: float = 3.0,
        stall_s: float = 1.0,
        program: str | None = None,
        link_factory: Callable[..., SerialLink] = SerialLink,
    ) -> None:
        if not (math.isfinite(time_scale) and time_scale > 0):
            raise ValueError(f"time_scale must be a finite number > 0, got {time_scale}")
        if not 1 <= max_outstanding <= 30:
            raise ValueError(f"max_outstanding must be in 1..30, got {max_outstanding}")
        self.port = port
        self.limits = limits
        self.home_pose = home_pose
        self.time_scale = time_scale
        self.request_timeout_s = request_timeout_s
        self.retries = retries
        self.max_outstanding = max_outstanding
        self.poll_interval_s = poll_interval_s
        self.settle_s = settle_s
        self.clear_on_connect = clear_on_connect
        self.pump_off_on_close = pump_off_on_close
        self.motion_horizon = motion_horizon
        self.link_lost_s = link_lost_s
        self.stall_s = stall_s
        self.program = program
        self._link_factory = link_factory
        self._motion = MotionParams(
            xyz_velocity=speed_mm_s,
            xyz_acceleration=acceleration_mm_s2,
            jump_height=jump_height_mm,
            z_limit=z_limit_mm,
        )
        self._link: SerialLink | None = None
        self._queue: CommandQueue | None = None
        self.info: DeviceInfo | None = None
        self._queued_pose: Pose | None = None  # where the last queued motion ends
        self._op_final: int | None = None  # last index of the operation in progress, once sent
        self.last_estop_write_s: float | None = None  # call -> force-stop frame written

    # --- connection ------------------------------------------------------------------

    def _open_link(self, port: str) -> SerialLink:
        link = self._link_factory(
            port, timeout_s=self.request_timeout_s, retries=self.retries, program=self.program
        )
        link.open()
        return link

    def _new_queue(self, link: SerialLink) -> CommandQueue:
        return CommandQueue(
            link,
            time_scale=self.time_scale,
            max_outstanding=self.max_outstanding,
            poll_interval_s=self.poll_interval_s,
            settle_s=self.settle_s,
            sync_attempts=1 + self.retries,
            motion_horizon=self.motion_horizon,
            link_lost_s=self.link_lost_s,
            stall_s=self.stall_s,
            on_clear=self._forget_queued_pose,
        )

    def connect(self) -> None:
        if self._link is not None:
            return
        port = self.port or auto_detect_port()
        link = self._open_link(port)
        self._link = link
        self._queue = self._new_queue(link)
        try:
            self.info = self._identify(link)
            log.info(
                "connected to %s (SN %s, firmware %s) on %s",
                self.info.name,
                self.info.serial_number,
                ".".join(map(str, self.info.version)),
                port,
            )
            self._check_identity(self.info.as_arm_info(), f"on {port}")
            if self.clear_on_connect:
                self._startup()
        except BaseException:
            self._link = self._queue = None
            link.close()
            raise

    def identity(self) -> ArmInfo:
        """The model, serial number and firmware version read from the arm at connect."""
        if self.info is None:
            raise ArmError("the DOBOT's identity is read at connect (call connect() first)")
        return self.info.as_arm_info()

    def _identify(self, link: SerialLink) -> DeviceInfo:
        try:
            name = p.unpack_string(link.request(p.get(p.Cmd.DEVICE_NAME)).params)
        except NoReply:
            if link.garbage_bytes or link.bytes_received:
                raise ArmLinkError(
                    f"the device on {link.port} is talking, but not the DOBOT protocol "
                    f"({link.bytes_received} bytes received, no valid reply to GetDeviceName)"
                ) from None
            raise ArmLinkError(
                f"no DOBOT answered on {link.port} (no reply to GetDeviceName within "
                f"{link.timeout_s:g} s x {1 + link.retries}); is the arm on and is this its port?"
            ) from None
        serial_number = p.unpack_string(link.request(p.get(p.Cmd.DEVICE_SN)).params)
        version = p.unpack_version(link.request(p.get(p.Cmd.DEVICE_VERSION)).params)
        return DeviceInfo(name, serial_number, version)

    def _startup(self) -> None:
        link = self._require()
        link.request(p.clear_alarms())
        link.request(p.queue_control(p.Cmd.QUEUE_STOP))
        link.request(p.queue_control(p.Cmd.QUEUE_CLEAR))
        link.request(p.queue_control(p.Cmd.QUEUE_START))
        self._send_parameters()
        self._queued_pose = self.pose()
        queue, gen = self._commands(), link.generation
        queue.wait_for(queue.sync(gen), gen)  # the queue runs: connect returns when idle

    def _send_parameters(self) -> None:
        link = self._require()
        h = self.home_pose
        link.request(p.home_params(h.x, h.y, h.z, h.r))
        link.request(p.ptp_joint_params((200.0,) * 4, (200.0,) * 4))
        self._send_speed()
        link.request(p.ptp_jump_params(self._motion.jump_height, self._motion.z_limit))
        link.request(p.ptp_common_params(100.0, 100.0))
        link.request(p.gripper(False, False, queued=False))  # pump off while idle

    def reconnect(self, port: str | None = None) -> ArmRecovery:
        """Reopen the link after an :class:`ArmLinkError` (on ``port``, else the configured
        port, else the one auto-detection finds now: a USB arm may come back on another path),
        check it is the same arm, and report pose, alarms, gripper and the queue index.

        Nothing is cleared and no motion is started: what the arm was still running when the
        link came back (at most the current motion and the gripper change and dwell after it)
        is waited for, so the state reported is settled (``queue_running`` says whether it was
        still running). If the arm restarted (its queue index went back) the parameters are
        sent again and the index relearnt."""
        old, queue = self._link, self._queue
        self._link = None
        if old is not None:
            old.close()
        if port is not None:
            self.port = port
        where = self.port or auto_detect_port()
        link = self._open_link(where)
        try:
            info = self._identify(link)
            if self.info is not None and info.serial_number != self.info.serial_number:
                raise ArmIdentityError(
                    f"the arm on {where} is #{info.serial_number}, not #"
                    f"{self.info.serial_number} that was connected before the link fault"
                )
            self._check_identity(info.as_arm_info(), f"on {where}")
            current = p.unpack_u64(link.request(p.get(p.Cmd.QUEUE_CURRENT_INDEX)).params)
        except BaseException:
            link.close()
            raise
        self.info = info
        self._link = link
        if queue is None:
            queue = self._new_queue(link)
        last = queue.last_index
        restarted = current < queue.current
        queue.link = link
        if restarted or last is None:
            log.warning(
                "the arm on %s restarted (queue index %d, was %d): parameters sent again",
                where,
                current,
                queue.current,
            )
            queue.cleared()
            self._queue = queue
            self._send_parameters()
            link.request(p.queue_control(p.Cmd.QUEUE_START))
        self._queue = queue
        running = not restarted and last is not None and current < last
        if running and not self.alarms():
            queue.wait_idle(link.generation)
            current = queue.current
        finished = (not restarted) and self._op_final is not None and current >= self._op_final
        pose = self.pose()
        self._queued_pose = pose
        recovery = ArmRecovery(
            pose=pose,
            alarms=self.alarms(),
            queue_running=running,
            operation_finished=finished,
            current_index=current,
            gripper=self._read_gripper(),
            serial=info.serial_number,
        )
        log.warning("arm reconnected on %s: %s", where, recovery.describe())
        return recovery

    def _read_gripper(self) -> GripperState | None:
        try:
            params = self._require().request(p.get(p.Cmd.GRIPPER), retries=0).params
        except NoReply:
            return None
        if len(params) < 2:
            return None
        if not params[0]:
            return GripperState.OFF
        return GripperState.CLOSED if params[1] else GripperState.OPEN

    def close(self) -> None:
        link, queue = self._link, self._queue
        self._link = self._queue = None
        if link is None:
            return
        if link.is_open and queue is not None and queue.outstanding:
            # a way out with commands still running (an exception, a signal): stop them first
            log.warning("closing with %d queued commands unfinished: force-stop", queue.outstanding)
            try:
                link.write_priority(FORCE_STOP_AND_CLEAR)
                link.priority_request(p.queue_control(p.Cmd.QUEUE_FORCE_STOP))
                link.priority_request(p.queue_control(p.Cmd.QUEUE_CLEAR))
            except ArmError as exc:
                log.error("force-stop on close: %s", exc)
        if link.is_open and self.clear_on_connect and self.pump_off_on_close:
            try:  # pump off when idle, best effort
                link.request(p.gripper(False, False, queued=False), retries=0)
            except ArmError as exc:
                log.debug("pump off on close: %s", exc)
        link.close()

    def __enter__(self) -> Self:
        self.connect()
        return self

    @property
    def is_connected(self) -> bool:
        return self._link is not None and self._link.is_open

    def _require(self) -> SerialLink:
        if self._link is None:
            raise ArmError("the DOBOT is not connected (call connect() first)")
        return self._link

    def _commands(self) -> CommandQueue:
        if self._queue is None:
            raise ArmError("the DOBOT is not connected (call connect() first)")
        return self._queue

    def _forget_queued_pose(self) -> None:
        self._queued_pose = None

    @property
    def link(self) -> SerialLink:
        return self._require()

    # --- reads and immediate sets ----------------------------------------------------

    def pose(self) -> Pose:
        reply = p.unpack_pose(self._require().request(p.get(p.Cmd.POSE)).params)
        return Pose(reply.x, reply.y, reply.z, reply.r)

    def joints(self) -> tuple[float, float, float, float]:
        return p.unpack_pose(self._require().request(p.get(p.Cmd.POSE)).params).joints

    def alarms(self) -> tuple[int, ...]:
        return p.unpack_alarms(self._require().request(p.get(p.Cmd.ALARMS)).params)

    def clear_alarms(self) -> None:
        self._require().request(p.clear_alarms())

    def queue_left_space(self) -> int | None:
        """Free slots in the firmware's command queue, or None where the firmware does not
        answer GetQueuedCmdLeftSpace (not every version does)."""
        try:
            reply = self._require().request(p.get(p.Cmd.QUEUE_LEFT_SPACE), retries=0)
        except NoReply:
            return None
        return p.unpack_u32(reply.params, "GetQueuedCmdLeftSpace")

    def set_speed(self, speed_mm_s: float, acceleration_mm_s2: float | None = None) -> None:
        if not (math.isfinite(speed_mm_s) and speed_mm_s > 0):
            raise ValueError(f"set_speed: speed_mm_s must be > 0, got {speed_mm_s!r}")
        if acceleration_mm_s2 is not None and not (
            math.isfinite(acceleration_mm_s2) and acceleration_mm_s2 > 0
        ):
            raise ValueError(
                f"set_speed: acceleration_mm_s2 must be > 0, got {acceleration_mm_s2!r}"
            )
        self._motion = replace(
            self._motion,
            xyz_velocity=speed_mm_s,
            xyz_acceleration=acceleration_mm_s2 or self._motion.xyz_acceleration,
        )
        if self._link is not None:
            self._send_speed()

    def _send_speed(self) -> None:
        m = self._motion
        self._require().request(
            p.ptp_coordinate_params(
                m.xyz_velocity, m.r_velocity, m.xyz_acceleration, m.r_acceleration
            )
        )

    # --- stopping --------------------------------------------------------------------

    def stop(self) -> None:
        """Pause after the current motion and drop the rest of the queue; waiters on dropped
        commands get :class:`ArmStopped`. The next command restarts execution."""
        link = self._require()
        link.request(p.queue_control(p.Cmd.QUEUE_STOP))
        link.request(p.queue_control(p.Cmd.QUEUE_CLEAR))
        self._commands().cleared(stopped=True)

    def emergency_stop(self) -> None:
        """Force-stop and clear, ahead of anything waiting, from any thread.

        The two frames are written straight to the port under the write lock only (never behind
        a transaction waiting for its reply); then, in the I/O slot, they are sent again with
        their acks awaited, and the queue state is re-read.
        """
        called = time.monotonic()
        link, queue = self._require(), self._commands()
        written = link.write_priority(FORCE_STOP_AND_CLEAR)  # bumps the generation
        queue.wake()
        self.last_estop_write_s = written - called
        log.warning(
            "EMERGENCY STOP: force-stop written %.1f ms after the call",
            self.last_estop_write_s * 1000,
        )
        try:
            link.priority_request(p.queue_control(p.Cmd.QUEUE_FORCE_STOP))
            link.priority_request(p.queue_control(p.Cmd.QUEUE_CLEAR))
        except ArmError as exc:
            raise ArmError(
                f"emergency stop written to {link.port} but not acknowledged: {exc}"
            ) from None
        finally:
            queue.cleared()
