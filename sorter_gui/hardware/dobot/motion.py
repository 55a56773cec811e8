"""The motion-time model shared by the emulator (to simulate motions) and the client (to derive
how long a wait may take before it is a timeout).

Each straight leg is a trapezoidal velocity profile; a JUMP is lift, travel at a safe height and
descent, as the firmware does it (travel height max(z_start, z_end) + jump height, capped by the
z limit but never below the higher end point).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

from sorter_gui.domain.angles import wrap_degrees
from sorter_gui.domain.arm import MoveMode, Pose


@dataclass(frozen=True)
class MotionParams:
    """Speeds as the firmware applies them (coordinate params scaled by the common ratios)."""

    xyz_velocity: float = 200.0  # mm/s
    r_velocity: float = 200.0  # deg/s
    xyz_acceleration: float = 200.0  # mm/s^2
    r_acceleration: float = 200.0  # deg/s^2
    velocity_ratio: float = 100.0  # %
    acceleration_ratio: float = 100.0  # %
    jump_height: float = 20.0  # mm
    z_limit: float = 100.0  # mm

    @property
    def effective_velocity(self) -> float:
        return max(self.xyz_velocity * self.velocity_ratio / 100.0, 1e-6)

    @property
    def effective_acceleration(self) -> float:
        return max(self.xyz_acceleration * self.acceleration_ratio / 100.0, 1e-6)


def travel_time_s(distance: float, velocity: float, acceleration: float) -> float:
    """Time of a rest-to-rest trapezoidal (or triangular) profile over ``distance``."""
    distance = abs(distance)
    if distance <= 0:
        return 0.0
    ramp = velocity * velocity / acceleration  # distance spent accelerating + decelerating
    if distance >= ramp:
        return distance / velocity + velocity / acceleration
    return 2.0 * math.sqrt(distance / acceleration)


def waypoints(start: Pose, target: Pose, mode: MoveMode, params: MotionParams) -> list[Pose]:
    """The corner points of the path from ``start`` to ``target`` (start included)."""
    if mode is not MoveMode.JUMP:
        return [start, target]
    high = max(start.z, target.z)
    top = max(high, min(high + params.jump_height, params.z_limit))
    return [
        start,
        Pose(start.x, start.y, top, start.r),
        Pose(target.x, target.y, top, target.r),
        target,
    ]


def motion_time_s(start: Pose, target: Pose, mode: MoveMode, params: MotionParams) -> float:
    """Seconds the arm needs for the motion (legs in sequence, rotation in parallel)."""
    points = waypoints(start, target, mode, params)
    v, a = params.effective_velocity, params.effective_acceleration
    linear = sum(travel_time_s(p.distance_to(q), v, a) for p, q in itertools.pairwise(points))
    rotation = travel_time_s(
        wrap_degrees(target.r - start.r),
        max(params.r_velocity * params.velocity_ratio / 100.0, 1e-6),
        max(params.r_acceleration * params.acceleration_ratio / 100.0, 1e-6),
    )
    return max(linear, rotation)


def interpolate(points: list[Pose], fraction: float) -> Pose:
    """The pose ``fraction`` (0..1) of the way along the path through ``points``."""
    fraction = min(max(fraction, 0.0), 1.0)
    lengths = [p.distance_to(q) for p, q in itertools.pairwise(points)]
    total = sum(lengths)
    first, last = points[0], points[-1]
    r = first.r + wrap_degrees(last.r - first.r) * fraction
    if total <= 0:
        return Pose(last.x, last.y, last.z, r)
    along = fraction * total
    for p, q, length in zip(points, points[1:], lengths, strict=False):
        if along <= length and length > 0:
            t = along / length
            return Pose(p.x + (q.x - p.x) * t, p.y + (q.y - p.y) * t, p.z + (q.z - p.z) * t, r)
        along -= length
    return Pose(last.x, last.y, last.z, r)
