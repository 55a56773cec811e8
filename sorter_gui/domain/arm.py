"""The arm's value types every layer shares: poses, the workspace limits, move modes, gripper
state, what an arm reports of itself, and the arm errors.

Units: millimetres and degrees in the arm's base frame (x forward, y left, z up, so angles are
counter-clockwise seen from above). ``r`` is the tool angle in the base frame (DOBOT: r = j1 + j4).
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, replace

from sorter_gui.domain.angles import wrap_degrees


class ArmError(RuntimeError):
    """The arm refused or failed a command; the message says which and why."""


class ArmLimitError(ArmError):
    """A target outside the workspace; raised before anything is sent to the arm."""


class ArmAlarm(ArmError):
    """The controller reported alarms (codes in ``alarms``)."""

    def __init__(self, message: str, alarms: tuple[int, ...] = ()) -> None:
        super().__init__(message)
        self.alarms = alarms


class ArmStopped(ArmError):
    """A motion was cut short by stop or emergency stop (ours, or one from elsewhere: the arm's
    queue stopped or cleared by another program or the arm's own controls)."""


class ArmLinkError(ArmError):
    """The link to the arm dropped, went silent or talks garbage. The arm may still be running
    what it was sent; :meth:`Arm.reconnect` reopens the link and reports the arm's state."""


class ArmInUse(ArmError):
    """Another program holds the arm; nothing was sent."""

    def __init__(self, port: str, program: str, pid: int | None) -> None:
        who = f"{program} (pid {pid})" if pid is not None else program
        super().__init__(f"arm on {port} is in use by {who}")
        self.port = port
        self.program = program
        self.pid = pid


class ArmIdentityError(ArmError):
    """The connected arm is not the one expected (its serial number differs)."""


class MoveMode(enum.Enum):
    JUMP = "jump"  # lift, travel at a safe height, descend (DOBOT PTP mode 0)
    MOVJ = "movj"  # joint-interpolated point to point (mode 1)
    MOVL = "movl"  # straight line (mode 2)


class GripperState(enum.Enum):
    OPEN = "open"
    CLOSED = "closed"
    OFF = "off"  # pump off, jaws relaxed


@dataclass(frozen=True)
class Pose:
    x: float
    y: float
    z: float
    r: float = 0.0

    def distance_to(self, other: Pose) -> float:
        return math.dist((self.x, self.y, self.z), (other.x, other.y, other.z))

    def with_z(self, z: float) -> Pose:
        return replace(self, z=z)


def _finite(pose: Pose) -> bool:
    return all(math.isfinite(v) for v in (pose.x, pose.y, pose.z, pose.r))


def _xy(pose: Pose) -> str:
    return f"({pose.x:.1f}, {pose.y:.1f})"


@dataclass(frozen=True)
class ArmLimits:
    """The reachable workspace. Defaults are a DOBOT Magician's: the reach annulus around the
    base axis, the z range, the base rotation range (j1 = atan2(y, x)) and the wrist servo's
    range (j4 = r - j1). ``[arm.limits]`` in the config builds one."""

    min_radius_mm: float = 135.0
    max_radius_mm: float = 320.0
    min_z_mm: float = -75.0
    max_z_mm: float = 150.0
    min_j4_deg: float = -135.0  # servo angle j4 = r - atan2(y, x)
    max_j4_deg: float = 135.0
    min_base_deg: float = -135.0  # base rotation j1 = atan2(y, x)
    max_base_deg: float = 135.0

    def __post_init__(self) -> None:
        for low, high in (
            ("min_radius_mm", "max_radius_mm"),
            ("min_z_mm", "max_z_mm"),
            ("min_j4_deg", "max_j4_deg"),
            ("min_base_deg", "max_base_deg"),
        ):
            a, b = getattr(self, low), getattr(self, high)
            if not (math.isfinite(a) and math.isfinite(b) and a < b):
                raise ValueError(f"ArmLimits: {low} ({a}) must be a number below {high} ({b})")
        if self.min_radius_mm < 0:
            raise ValueError(f"ArmLimits: min_radius_mm must be >= 0, got {self.min_radius_mm}")
        if not -180.0 <= self.min_base_deg < self.max_base_deg <= 180.0:
            raise ValueError("ArmLimits: the base rotation range must lie within [-180, 180] deg")

    def j4_of(self, pose: Pose) -> float:
        return wrap_degrees(pose.r - math.degrees(math.atan2(pose.y, pose.x)))

    def violation(self, pose: Pose) -> str | None:
        """Name the first limit ``pose`` breaks, or None when it is reachable."""
        if not _finite(pose):
            return f"target {pose} is not a finite number"
        radius = math.hypot(pose.x, pose.y)
        if radius < self.min_radius_mm:
            return f"reach radius {radius:.1f} mm < min_radius_mm {self.min_radius_mm:g}"
        if radius > self.max_radius_mm:
            return f"reach radius {radius:.1f} mm > max_radius_mm {self.max_radius_mm:g}"
        if pose.z < self.min_z_mm:
            return f"z {pose.z:.1f} mm < min_z_mm {self.min_z_mm:g}"
        if pose.z > self.max_z_mm:
            return f"z {pose.z:.1f} mm > max_z_mm {self.max_z_mm:g}"
        base = math.degrees(math.atan2(pose.y, pose.x))
        if not self.min_base_deg <= base <= self.max_base_deg:
            return (
                f"base rotation {base:.1f} deg outside "
                f"[min_base_deg {self.min_base_deg:g}, max_base_deg {self.max_base_deg:g}]"
            )
        j4 = self.j4_of(pose)
        if not self.min_j4_deg <= j4 <= self.max_j4_deg:
            return (
                f"rotation j4 {j4:.1f} deg outside [{self.min_j4_deg:g}, {self.max_j4_deg:g}] "
                f"(r {pose.r:.1f} deg at base angle "
                f"{math.degrees(math.atan2(pose.y, pose.x)):.1f} deg)"
            )
        return None

    def check(self, pose: Pose) -> None:
        """Raise :class:`ArmLimitError` naming the limit when ``pose`` is out of reach."""
        problem = self.violation(pose)
        if problem is not None:
            raise ArmLimitError(f"target refused: {problem}")

    def segment_violation(self, start: Pose, end: Pose) -> str | None:
        """What a straight (MOVL) move from ``start`` to ``end`` breaks on its way, or None.

        Both ends must be reachable; in between the segment must keep out of the inner reach
        radius (its closest approach to the base axis) and sweep the base only inside its range
        (the base angle turns monotonically along a segment that misses the axis)."""
        if not (_finite(start) and _finite(end)):
            return f"linear move from {start} to {end} is not a finite number"
        dx, dy = end.x - start.x, end.y - start.y
        length2 = dx * dx + dy * dy
        t = 0.0 if length2 == 0 else min(max(-(start.x * dx + start.y * dy) / length2, 0.0), 1.0)
        closest = math.hypot(start.x + t * dx, start.y + t * dy)
        if closest < self.min_radius_mm:
            return (
                f"linear move from {_xy(start)} to {_xy(end)} passes {closest:.1f} mm from the "
                f"base axis < min_radius_mm {self.min_radius_mm:g}"
            )
        for label, pose in (("start", start), ("end", end)):
            problem = self.violation(pose)
            if problem is not None:
                return f"linear move {label} {problem}"
        a0 = math.degrees(math.atan2(start.y, start.x))
        turn = math.degrees(
            math.atan2(start.x * end.y - start.y * end.x, start.x * end.x + start.y * end.y)
        )
        swept_to = a0 + turn
        if not self.min_base_deg <= swept_to <= self.max_base_deg:
            return (
                f"linear move from {_xy(start)} to {_xy(end)} turns the base through "
                f"{wrap_degrees(swept_to):.1f} deg the short way round, outside "
                f"[min_base_deg {self.min_base_deg:g}, max_base_deg {self.max_base_deg:g}]"
            )
        return None

    def move_violation(
        self, start: Pose, target: Pose, mode: MoveMode, lift_z: float | None = None
    ) -> str | None:
        """What a move from ``start`` breaks, or None: a MOVL along its whole segment, a JUMP at
        its target and at its lift height ``lift_z`` (both corners of the travel), a MOVJ (joint
        interpolated, every joint between its end values) at its target."""
        if mode is MoveMode.MOVL:
            return self.segment_violation(start, target)
        problem = self.violation(target)
        if problem is not None or mode is not MoveMode.JUMP or lift_z is None:
            return problem
        if not math.isfinite(lift_z):
            return f"jump lift height {lift_z} is not a finite number"
        for corner in (start.with_z(lift_z), target.with_z(lift_z)):
            problem = self.violation(corner)
            if problem is not None:
                return f"jump lift at z {lift_z:.1f} mm: {problem}"
        return None

    def check_move(
        self, start: Pose, target: Pose, mode: MoveMode, lift_z: float | None = None
    ) -> None:
        """Raise :class:`ArmLimitError` when :meth:`move_violation` finds a problem."""
        problem = self.move_violation(start, target, mode, lift_z)
        if problem is not None:
            raise ArmLimitError(f"target refused: {problem}")

    def fit_rotation(self, pose: Pose) -> Pose:
        """Use the gripper's 180° symmetry: of r and r ± 180 pick the one inside the j4 range
        (the one nearest the middle of the range). Raises if none fits."""
        base = math.degrees(math.atan2(pose.y, pose.x))
        middle = (self.min_j4_deg + self.max_j4_deg) / 2
        candidates = [wrap_degrees(pose.r + k * 180.0) for k in (0, 1, -1)]
        fitting = [
            r for r in candidates if self.min_j4_deg <= wrap_degrees(r - base) <= self.max_j4_deg
        ]
        if not fitting:
            self.check(pose)  # raises with the limit named
        best = min(fitting, key=lambda r: abs(wrap_degrees(r - base) - middle))
        return replace(pose, r=best)


@dataclass(frozen=True)
class ArmInfo:
    """Which arm this is, as the device itself reports it (not the port it is on)."""

    model: str
    serial: str
    firmware: str = ""


@dataclass(frozen=True)
class ArmRecovery:
    """The arm's state as :meth:`Arm.reconnect` found it after a link fault.

    ``operation_finished``: the operation the fault interrupted (a move, a pick cycle) had sent
    all its commands and the arm's queue index shows they all ran; False when it cannot be
    shown (commands never sent, the arm restarted, the index reset). ``queue_running``: commands
    sent before the fault had not all finished when the link came back."""

    pose: Pose
    alarms: tuple[int, ...]
    queue_running: bool
    operation_finished: bool
    current_index: int | None = None
    gripper: GripperState | None = None
    serial: str = ""

    def describe(self) -> str:
        p = self.pose
        parts = [
            f"arm at ({p.x:.1f}, {p.y:.1f}, {p.z:.1f}) r {p.r:.1f}",
            "last operation finished" if self.operation_finished else "last operation cut short",
            "queue still running" if self.queue_running else "queue idle",
        ]
        if self.gripper is not None:
            parts.append(f"gripper {self.gripper.value}")
        codes = ", ".join(f"0x{a:02X}" for a in self.alarms)
        parts.append(f"alarms {codes}" if codes else "no alarms")
        return "; ".join(parts)


@dataclass(frozen=True)
class PickParams:
    """Heights and timing of one pick-and-place cycle."""

    grip_z_mm: float = -50.0
    approach_z_mm: float = -20.0
    drop_z_mm: float = -20.0
    dwell_s: float = 0.3
