"""The arm interface every backend (simulated, DOBOT Magician) implements, and its safety limits.

Units: millimetres and degrees in the arm's base frame (x forward, y left, z up, so angles are
counter-clockwise seen from above). ``r`` is the tool angle in the base frame (DOBOT: r = j1 + j4).

Gripper convention (shared by every backend and the calibration): at tool angle ``r`` the jaws
close along the table direction ``r + 90 + mount_offset`` degrees, so a part whose long axis lies
at table angle ``theta`` is held across its body when ``r = theta + mount_offset`` (mod 180).
"""

from __future__ import annotations

import abc
import math
from types import TracebackType

from sorter_gui.domain.arm import (
    ArmIdentityError,
    ArmInfo,
    ArmLimitError,
    ArmLimits,
    ArmRecovery,
    GripperState,
    MoveMode,
    PickParams,
    Pose,
)


class Arm(abc.ABC):
    """A pick-and-place arm. Blocking calls; every target (and every move's path) is checked
    against ``limits`` before anything moves. ``emergency_stop()`` may be called from any thread.

    ``expected_serial``: when set (by the calibration binding), :meth:`connect` and
    :meth:`reconnect` refuse an arm whose own serial number differs
    (:class:`ArmIdentityError`); ``expected_by`` says who expects it (for the message)."""

    name: str = "arm"
    limits: ArmLimits = ArmLimits()
    expected_serial: str | None = None
    expected_by: str = ""

    @abc.abstractmethod
    def connect(self) -> None: ...

    @abc.abstractmethod
    def close(self) -> None: ...

    @property
    @abc.abstractmethod
    def is_connected(self) -> bool: ...

    @abc.abstractmethod
    def home(self) -> None: ...

    @abc.abstractmethod
    def move_to(self, target: Pose, mode: MoveMode = MoveMode.JUMP) -> None:
        """Move and wait until the motion has finished."""

    @abc.abstractmethod
    def set_gripper(self, state: GripperState) -> None: ...

    @abc.abstractmethod
    def dwell(self, seconds: float) -> None:
        """Wait in the arm's own time (a queued wait on the DOBOT; scaled time in the sim)."""

    @abc.abstractmethod
    def pose(self) -> Pose: ...

    @abc.abstractmethod
    def alarms(self) -> tuple[int, ...]: ...

    @abc.abstractmethod
    def clear_alarms(self) -> None: ...

    @abc.abstractmethod
    def stop(self) -> None:
        """Stop after the current motion (the queue pauses)."""

    @abc.abstractmethod
    def emergency_stop(self) -> None:
        """Abort the current motion and drop everything queued; thread-safe and immediate."""

    @abc.abstractmethod
    def set_speed(self, speed_mm_s: float, acceleration_mm_s2: float | None = None) -> None:
        """Change travel speed (mm/s) and optionally acceleration (mm/s²)."""

    @abc.abstractmethod
    def identity(self) -> ArmInfo:
        """The arm's own model and serial number (the DOBOT's are read from the device at
        connect); raises :class:`ArmError` when not known yet."""

    @abc.abstractmethod
    def reconnect(self) -> ArmRecovery:
        """After an :class:`ArmLinkError`: reopen the link, re-read pose, alarms and the queue
        index, and report them. Starts no motion and clears nothing; refuses another arm."""

    def expect_serial(self, serial: str | None, by: str = "") -> None:
        """Refuse, at every (re)connect, an arm whose serial number is not ``serial``."""
        self.expected_serial = serial
        self.expected_by = by

    def _check_identity(self, found: ArmInfo, where: str) -> None:
        expected = self.expected_serial
        if expected is not None and found.serial != expected:
            by = f"{self.expected_by} was made with" if self.expected_by else "expected"
            raise ArmIdentityError(
                f"{by} arm #{expected}, but the arm {where} is #{found.serial} "
                "(another arm: calibrate this one, or connect the right arm)"
            )

    def jump_top_z(self, start: Pose, target: Pose) -> float:
        """The height a JUMP from ``start`` to ``target`` travels at (backends override with
        their own jump height)."""
        return max(start.z, target.z) + 20.0

    def check_move(self, start: Pose, target: Pose, mode: MoveMode) -> None:
        """Refuse (:class:`ArmLimitError`) a move whose target or path leaves the limits."""
        lift = self.jump_top_z(start, target) if mode is MoveMode.JUMP else None
        self.limits.check_move(start, target, mode, lift)

    def pick_targets(
        self, start: Pose, pick: Pose, drop: Pose, params: PickParams
    ) -> tuple[Pose, Pose, Pose]:
        """(above, grasp, release) of a pick cycle from ``start``, every move of it checked
        (path and lift heights included) before anything is sent."""
        if not (math.isfinite(params.dwell_s) and params.dwell_s >= 0):
            raise ArmLimitError(f"target refused: dwell_s {params.dwell_s!r} is not a time >= 0")
        above = self.limits.fit_rotation(Pose(pick.x, pick.y, params.approach_z_mm, pick.r))
        grasp = above.with_z(params.grip_z_mm)
        release = self.limits.fit_rotation(Pose(drop.x, drop.y, params.drop_z_mm, above.r))
        here = start
        for target, mode in (
            (above, MoveMode.JUMP),
            (grasp, MoveMode.MOVL),
            (above, MoveMode.MOVL),
            (release, MoveMode.JUMP),
        ):
            self.check_move(here, target, mode)
            here = target
        return above, grasp, release

    def pick_and_place(self, pick: Pose, drop: Pose, params: PickParams = PickParams()) -> None:
        """Jump above the part with the gripper turned to it, open, descend, close, dwell, lift,
        jump to the drop place, open, dwell. All moves are checked before the first motion."""
        above, grasp, release = self.pick_targets(self.pose(), pick, drop, params)
        self.move_to(above, MoveMode.JUMP)
        self.set_gripper(GripperState.OPEN)
        self.dwell(params.dwell_s)
        self.move_to(grasp, MoveMode.MOVL)
        self.set_gripper(GripperState.CLOSED)
        self.dwell(params.dwell_s)
        self.move_to(above, MoveMode.MOVL)
        self.move_to(release, MoveMode.JUMP)
        self.set_gripper(GripperState.OPEN)
        self.dwell(params.dwell_s)

    def push_targets(
        self, here: Pose, start: Pose, end: Pose, approach_z_mm: float
    ) -> tuple[Pose, Pose, Pose, Pose]:
        """(above start, start, end, above end) of a push from ``here``, every move of it
        checked (paths and lift heights included) before anything is sent."""
        above = self.limits.fit_rotation(start.with_z(approach_z_mm))
        low = above.with_z(start.z)
        slid = Pose(end.x, end.y, start.z, above.r)
        lifted = slid.with_z(approach_z_mm)
        for a, b, mode in (
            (here, above, MoveMode.JUMP),
            (above, low, MoveMode.MOVL),
            (low, slid, MoveMode.MOVL),
            (slid, lifted, MoveMode.MOVL),
        ):
            self.check_move(a, b, mode)
        return above, low, slid, lifted

    def push(self, start: Pose, end: Pose, approach_z_mm: float) -> None:
        """Slide what lies in the way along the table: jump above ``start`` with the gripper
        closed, go down to ``start.z``, move straight to ``end`` (at the same height), lift to
        ``approach_z_mm``. All moves are checked before the first motion."""
        above, low, slid, lifted = self.push_targets(self.pose(), start, end, approach_z_mm)
        self.move_to(above, MoveMode.JUMP)
        self.set_gripper(GripperState.CLOSED)
        self.move_to(low, MoveMode.MOVL)
        self.move_to(slid, MoveMode.MOVL)
        self.move_to(lifted, MoveMode.MOVL)

    def move_clear(self, target: Pose) -> None:
        """Jump to ``target`` (its rotation fitted to the wrist), checked before it moves: out of
        the camera's way before a look."""
        here = self.pose()
        target = self.limits.fit_rotation(target)
        self.check_move(here, target, MoveMode.JUMP)
        self.move_to(target, MoveMode.JUMP)

    def __enter__(self) -> Arm:
        self.connect()
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()
