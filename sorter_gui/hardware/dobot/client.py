"""``DobotMagician``: the :class:`~sorter_gui.hardware.arm.Arm` backend for a real DOBOT Magician
(or its emulator) over its serial protocol.

Motions, gripper changes and dwells are queued commands (:mod:`.command_queue` sends them and
waits on the firmware's current index); reads and parameter sets are immediate requests on the
:class:`~sorter_gui.hardware.dobot.link.SerialLink`. Every target is checked against the limits
before anything is sent (a linear move along its whole segment, a jump at its lift height); the
emergency stop goes straight to the wire. Motions go out one at a time (the short queued horizon
of :mod:`.command_queue`), so however this process ends, no motion after the current one runs.
The connection, identity, recovery, reads and stops are in :mod:`.connection`; this module adds
the queued commands.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

from sorter_gui.domain.arm import ArmAlarm, GripperState, MoveMode, PickParams, Pose
from sorter_gui.hardware.dobot import protocol as p
from sorter_gui.hardware.dobot.connection import DobotConnection
from sorter_gui.hardware.dobot.motion import motion_time_s

if TYPE_CHECKING:
    from sorter_gui.config import ArmConfig

PTP_MODE = {
    MoveMode.JUMP: p.PtpMode.JUMP_XYZ,
    MoveMode.MOVJ: p.PtpMode.MOVJ_XYZ,
    MoveMode.MOVL: p.PtpMode.MOVL_XYZ,
}
GRIPPER_BYTES = {
    GripperState.OPEN: (True, False),
    GripperState.CLOSED: (True, True),
    GripperState.OFF: (False, False),
}
DEFAULT_PICK = PickParams()
HOMING_EXTRA_S = 25.0  # homing runs a slow search the motion model does not cover


class DobotMagician(DobotConnection):
    """A DOBOT Magician with a pneumatic gripper on a serial port: the connection, reads and
    stops of :class:`~sorter_gui.hardware.dobot.connection.DobotConnection` (its parameters are
    documented there) and the queued commands."""

    name = "dobot"

    @classmethod
    def from_config(cls, config: ArmConfig, **options: Any) -> DobotMagician:
        """Build from the ``[arm]`` section of the application config (``backend = "dobot"``,
        ``[arm.limits]``); ``options`` override or add constructor arguments (timeouts, ...)."""
        options.setdefault("limits", config.limits.build())
        options.setdefault("speed_mm_s", config.speed_mm_s)
        options.setdefault("acceleration_mm_s2", config.acceleration_mm_s2)
        options.setdefault("jump_height_mm", config.jump_height_mm)
        return cls(config.port, **options)

    # --- queued commands -------------------------------------------------------------

    def jump_top_z(self, start: Pose, target: Pose) -> float:
        high = max(start.z, target.z)
        return max(high, min(high + self._motion.jump_height, self._motion.z_limit))

    def home(self) -> None:
        gen = self._begin()
        start = self._queued_pose or self.pose()
        duration = motion_time_s(start, self.home_pose, MoveMode.MOVJ, self._motion)
        index = self._enqueue(
            p.home(), duration + HOMING_EXTRA_S, "HOME", gen, motion=True, steady=False
        )
        self._op_final = index
        self._queued_pose = self.home_pose
        self._wait_for(index, gen)

    def move_to(self, target: Pose, mode: MoveMode = MoveMode.JUMP) -> None:
        self.check_move(self._start_pose(), target, mode)  # a linear move: its whole segment
        gen = self._begin()
        index = self._queue_move(target, mode, gen)
        self._op_final = index
        self._wait_for(index, gen)

    def _start_pose(self) -> Pose:
        """Where the next queued motion starts: the end of the last one, else the arm's pose."""
        return self._queued_pose or self.pose()

    def set_gripper(self, state: GripperState) -> None:
        gen = self._begin()
        index = self._op_final = self._queue_gripper(state, gen)
        self._wait_for(index, gen)

    def dwell(self, seconds: float) -> None:
        if not (math.isfinite(seconds) and seconds >= 0):
            raise ValueError(f"dwell: seconds must be >= 0, got {seconds!r}")
        gen = self._begin()
        index = self._op_final = self._queue_wait(seconds, gen)
        self._wait_for(index, gen)

    def pick_and_place(self, pick: Pose, drop: Pose, params: PickParams = DEFAULT_PICK) -> None:
        """The same cycle as :meth:`Arm.pick_and_place`, sent motion by motion (each with the
        gripper change and dwell after it) and waited on at the end; every move is checked
        before the first command is sent. The pump is switched off at the end (the arm is idle
        until the next cycle)."""
        above, grasp, release = self.pick_targets(self._start_pose(), pick, drop, params)
        gen = self._begin()
        self._queue_move(above, MoveMode.JUMP, gen)
        self._queue_gripper(GripperState.OPEN, gen)
        self._queue_wait(params.dwell_s, gen)
        self._queue_move(grasp, MoveMode.MOVL, gen)
        self._queue_gripper(GripperState.CLOSED, gen)
        self._queue_wait(params.dwell_s, gen)
        self._queue_move(above, MoveMode.MOVL, gen)
        self._queue_move(release, MoveMode.JUMP, gen)
        self._queue_gripper(GripperState.OPEN, gen)
        self._queue_wait(params.dwell_s, gen)
        last = self._op_final = self._queue_gripper(GripperState.OFF, gen)
        self._wait_for(last, gen)

    def queue_move(self, target: Pose, mode: MoveMode = MoveMode.JUMP) -> int:
        """Enqueue a checked move without waiting for it (waits only while ``max_outstanding``
        commands are in flight, and under the short horizon until the queue is idle); returns
        its queued index for :meth:`wait_for_index`."""
        self.check_move(self._start_pose(), target, mode)
        return self._queue_move(target, mode, self._begin())

    def wait_for_index(self, index: int) -> None:
        """Block until the queued command ``index`` (from :meth:`queue_move`) has finished."""
        self._wait_for(index, self._require().generation)

    def wait_idle(self) -> None:
        """Wait until every queued command has finished."""
        self._commands().wait_idle(self._require().generation)

    def _begin(self) -> int:
        """Refuse to start while alarms are active; return the e-stop generation the operation
        starts in (anything it sends or waits for later raises :class:`ArmStopped` once an
        e-stop has bumped it)."""
        gen = self._require().generation
        self._op_final = None
        alarms = self.alarms()
        if alarms:
            raise ArmAlarm(
                f"arm has active alarms: {p.describe_alarms(alarms)}; clear them first", alarms
            )
        return gen

    def _queue_move(self, target: Pose, mode: MoveMode, gen: int) -> int:
        start = self._queued_pose or self.pose()
        duration = motion_time_s(start, target, mode, self._motion)
        frame = p.ptp(PTP_MODE[mode], target.x, target.y, target.z, target.r)
        index = self._enqueue(frame, duration, f"{mode.name} to {target}", gen, motion=True)
        self._queued_pose = target
        return index

    def _queue_gripper(self, state: GripperState, gen: int) -> int:
        enable, grip = GRIPPER_BYTES[state]
        return self._enqueue(p.gripper(enable, grip), 0.0, f"gripper {state.value}", gen)

    def _queue_wait(self, seconds: float, gen: int) -> int:
        ms = round(seconds * 1000)
        return self._enqueue(p.wait_ms(ms), ms / 1000.0, f"WAIT {ms} ms", gen)

    def _enqueue(
        self,
        frame: p.Frame,
        duration_s: float,
        what: str,
        gen: int,
        *,
        motion: bool = False,
        steady: bool | None = None,
    ) -> int:
        return self._commands().enqueue(frame, duration_s, what, gen, motion=motion, steady=steady)

    def _wait_for(self, index: int, gen: int) -> None:
        self._commands().wait_for(index, gen)

    def set_suction(self, on: bool) -> None:
        """Switch a suction cup (the other end effector) on or off, queued, and wait."""
        gen = self._begin()
        frame = p.suction(True, on) if on else p.suction(False, False)
        index = self._enqueue(frame, 0.0, f"suction {'on' if on else 'off'}", gen)
        self._wait_for(index, gen)
