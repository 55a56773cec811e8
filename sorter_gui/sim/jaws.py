"""The gripper's two jaws on the table: what they meet when they come down open and close.

The jaws (:class:`Jaws`, sizes from ``[arm]``: ``jaw_width_mm`` along the part,
``jaw_thickness_mm`` across it, ``jaw_opening_mm`` between them when open) stand either side of
the tool point across the gripper's axis (``r`` + 90 degrees, the way they close).
:func:`check_jaws` lays them on the table at the grasp: a neighbour or a stranger between the
open jaws and the part blocks the grasp (the closing jaws catch it first); one under a jaw is
pushed aside when the jaw catches its edge (moved outwards just clear of it) and blocks the
grasp when the jaw comes down on its middle. A flat thing (tape) is pressed down and stays; the
part the grasped one lies on is below the jaws and is not touched. :func:`grasp_target` is the
part the closing jaws go for: the topmost one under the tool point, else the nearest.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

import numpy as np

from sorter_gui.domain.arm import Pose
from sorter_gui.sim.scene import SimPart, _rect_corners


@dataclass(frozen=True)
class Jaws:
    """The two jaws' size (mm): DOBOT-gripper-like defaults."""

    width_mm: float = 7.0
    thickness_mm: float = 2.5
    opening_mm: float = 11.0

    def footprints(self, x: float, y: float, r_deg: float) -> list[np.ndarray]:
        """The two jaws' corners (4x2 mm each) open around (x, y), their axis (along the part
        they grasp) at ``r_deg``."""
        e1 = np.array([math.cos(math.radians(r_deg)), math.sin(math.radians(r_deg))])
        e2 = np.array([-e1[1], e1[0]])
        out = []
        for sgn in (-1.0, 1.0):
            c = np.array([x, y]) + sgn * (self.opening_mm / 2 + self.thickness_mm / 2) * e2
            hw, ht = self.width_mm / 2, self.thickness_mm / 2
            out.append(np.array([c + a * hw * e1 + b * ht * e2 for a, b in _SIGNS]))
        return out

    def sweeps(self, x: float, y: float, r_deg: float, inner_mm: float) -> list[np.ndarray]:
        """What the two closing jaws sweep between their open place and ``inner_mm`` from the
        axis (the grasped part's side): anything there is caught before the part."""
        e1 = np.array([math.cos(math.radians(r_deg)), math.sin(math.radians(r_deg))])
        e2 = np.array([-e1[1], e1[0]])
        out = []
        lo, hi = inner_mm, self.opening_mm / 2
        if hi <= lo:
            return out
        for sgn in (-1.0, 1.0):
            c = np.array([x, y]) + sgn * (lo + hi) / 2 * e2
            hw, ht = self.width_mm / 2, (hi - lo) / 2
            out.append(np.array([c + a * hw * e1 + b * ht * e2 for a, b in _SIGNS]))
        return out


_SIGNS = ((-1, -1), (1, -1), (1, 1), (-1, 1))


def polygons_overlap(pa: np.ndarray, pb: np.ndarray) -> bool:
    """Whether two convex quadrilaterals (4x2) intersect (separating axis test)."""
    for poly in (pa, pb):
        for i in range(4):
            edge = poly[(i + 1) % 4] - poly[i]
            axis = np.array([-edge[1], edge[0]])
            qa, qb = pa @ axis, pb @ axis
            if qa.max() <= qb.min() or qb.max() <= qa.min():
                return False
    return True


def contains(part: SimPart, x: float, y: float, grow_mm: float = 0.0) -> bool:
    a = math.radians(part.angle_deg)
    dx, dy = x - part.x_mm, y - part.y_mm
    along = dx * math.cos(a) + dy * math.sin(a)
    across = -dx * math.sin(a) + dy * math.cos(a)
    return abs(along) <= part.length_mm / 2 + grow_mm and abs(across) <= part.width_mm / 2 + grow_mm


def grasp_target(tool: Pose, parts: Mapping[str, SimPart], levels: Mapping[str, int]) -> SimPart:
    """The part the jaws close on: the topmost under the tool point (1 mm of slack), else the
    one whose centre is nearest."""
    under = [p for p in parts.values() if contains(p, tool.x, tool.y, 1.0)]
    if under:
        return max(under, key=lambda p: (levels.get(p.id, 0), -_dist(p, tool)))
    return min(parts.values(), key=lambda p: _dist(p, tool))


def _dist(part: SimPart, tool: Pose) -> float:
    return math.hypot(part.x_mm - tool.x, part.y_mm - tool.y)


FLAT_MM = 0.3  # a jaw presses a thing this flat (tape) to the table and goes on


@dataclass(frozen=True)
class JawCheck:
    """What the open jaws found: the parts they push aside (moved copies) and the one they
    came down on (None: the grasp can close)."""

    pushed: tuple[SimPart, ...] = ()
    blocked_by: SimPart | None = None


def check_jaws(
    jaws: Jaws,
    tool: Pose,
    target: SimPart,
    others: Iterable[SimPart],
    below: Iterable[str] = (),
    offset_deg: float = 0.0,
) -> JawCheck:
    """Lay the open jaws at ``tool`` around ``target``; ``below``: ids under the target's level
    (its supports), which the jaws pass above; ``offset_deg``: the gripper's mounting offset
    (the jaws' axis is at ``tool.r - offset_deg``)."""
    axis = tool.r - offset_deg
    feet = jaws.footprints(tool.x, tool.y, axis)
    e1 = np.array([math.cos(math.radians(axis)), math.sin(math.radians(axis))])
    e2 = np.array([-e1[1], e1[0]])
    skip = set(below) | {target.id}
    gaps = jaws.sweeps(tool.x, tool.y, axis, target.width_mm / 2 + 0.2)
    pushed: list[SimPart] = []
    for other in others:
        if other.id in skip or other.height_mm < FLAT_MM:
            continue
        reach = math.hypot(other.length_mm, other.width_mm) / 2 + jaws.opening_mm + jaws.width_mm
        if _dist(other, tool) > reach:
            continue
        corners = _rect_corners(other, 0.0)
        if any(polygons_overlap(corners, gap) for gap in gaps):
            return JawCheck(tuple(pushed), other)  # between the jaws: they close on it first
        for sgn, foot in zip((-1.0, 1.0), feet, strict=True):
            if not polygons_overlap(corners, foot):
                continue
            rel = corners - np.array([tool.x, tool.y])
            out = sgn * (rel @ e2)  # how far out along this jaw's side each corner lies
            centre_out = sgn * float(np.dot(np.array(other.center) - [tool.x, tool.y], e2))
            jaw_mid = jaws.opening_mm / 2 + jaws.thickness_mm / 2
            if centre_out < jaw_mid:  # the jaw lands on it from outside: it is in the way
                return JawCheck(tuple(pushed), other)
            # the jaw catches its inner edge: it slides outwards, clear of the jaw
            clear = jaws.opening_mm / 2 + jaws.thickness_mm - float(out.min()) + 0.2
            step = sgn * clear * e2
            pushed.append(other.moved(other.x_mm + step[0], other.y_mm + step[1]))
            break
    return JawCheck(tuple(pushed), None)
