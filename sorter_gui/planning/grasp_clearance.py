"""Does a grasp have room? The gripper's jaws laid on the table (mm) against what else lies there.

A grasp at jaw axis ``a`` (table degrees; the jaws stand either side of the axis and close across
it) needs two things free: the gap each jaw sweeps between its open place and the part's side as
it closes (anything there is caught before the part), and each open jaw's footprint, where a jaw
may catch the outer edge of a thing (it slides aside) but must not come down on its middle. What
else lies there are the other detections' oriented footprints (:class:`Footprint`: parts, and
strangers the job never picks) and, through an :data:`Occupancy` callback, the frame's foreground
that no detection explains (a thing the detector missed still takes room).

:func:`choose_grasp` tries the two symmetric grasps first (the same footprints; they differ only in
the wrist's reach), then angles further and further off the part's axis within its tolerance, and
returns the first free one or why none is (:class:`GraspChoice`). :func:`lies_on` says which
detections overlap enough that one must lie on the other. Pure geometry: no Qt, no camera.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import cv2
import numpy as np

Polygon = np.ndarray  # (4, 2) corners in table mm, in order around the quadrilateral
#: the fraction (0..1) of a polygon (table mm) covered by foreground no detection explains
Occupancy = Callable[[Polygon], float]
UNSEEN = "unseen"  # the blocker's name when unexplained foreground is in the way


@dataclass(frozen=True)
class JawGeometry:
    """The gripper's two jaws (mm): ``width_mm`` along the part, ``thickness_mm`` across it,
    ``opening_mm`` between them when open."""

    width_mm: float = 7.0
    thickness_mm: float = 2.5
    opening_mm: float = 11.0

    def open_footprints(self, x: float, y: float, axis_deg: float) -> list[Polygon]:
        """The two open jaws' footprints around (x, y), their long side along ``axis_deg``."""
        offset = self.opening_mm / 2 + self.thickness_mm / 2
        return [
            rectangle(x, y, axis_deg, self.width_mm, self.thickness_mm, side * offset)
            for side in (-1.0, 1.0)
        ]

    def sweeps(self, x: float, y: float, axis_deg: float, inner_mm: float) -> list[Polygon]:
        """What the two closing jaws pass over between their open place and ``inner_mm`` from
        the axis (the part's side)."""
        outer = self.opening_mm / 2
        if outer <= inner_mm:
            return []
        mid, depth = (outer + inner_mm) / 2, outer - inner_mm
        return [rectangle(x, y, axis_deg, self.width_mm, depth, side * mid) for side in (-1.0, 1.0)]

    def closed_footprint(self, x: float, y: float, axis_deg: float) -> Polygon:
        """The closed jaws, side by side: ``width_mm`` along the axis, two thicknesses across."""
        return rectangle(x, y, axis_deg, self.width_mm, 2 * self.thickness_mm)


def rectangle(
    x: float, y: float, axis_deg: float, length: float, width: float, across: float = 0.0
) -> Polygon:
    """Corners of a ``length`` x ``width`` rectangle whose long side lies along ``axis_deg``,
    centred ``across`` mm off (x, y) to the axis' left."""
    e1 = np.array([math.cos(math.radians(axis_deg)), math.sin(math.radians(axis_deg))])
    e2 = np.array([-e1[1], e1[0]])
    centre = np.array([x, y]) + across * e2
    hl, hw = length / 2, width / 2
    return np.array([centre + a * hl * e1 + b * hw * e2 for a, b in _SIGNS])


_SIGNS = ((-1, -1), (1, -1), (1, 1), (-1, 1))


def separation_mm(pa: Polygon, pb: Polygon) -> float:
    """The widest gap between two convex polygons along their edges' normals (separating
    axes): positive when they are apart (a lower bound on their distance), else <= 0."""
    best = -math.inf
    for poly in (pa, pb):
        n = len(poly)
        for i in range(n):
            edge = poly[(i + 1) % n] - poly[i]
            norm = math.hypot(edge[0], edge[1])
            if norm == 0:
                continue
            axis = np.array([-edge[1], edge[0]]) / norm
            qa, qb = pa @ axis, pb @ axis
            best = max(best, float(qb.min() - qa.max()), float(qa.min() - qb.max()))
    return best


def overlap(pa: Polygon, pb: Polygon, margin_mm: float = 0.0) -> bool:
    """Whether two convex polygons come within ``margin_mm`` of each other (touching is not)."""
    return separation_mm(pa, pb) < margin_mm


def overlap_area(pa: Polygon, pb: Polygon) -> float:
    """The area (mm²) two convex polygons share."""
    area, _ = cv2.intersectConvexConvex(pa.astype(np.float32), pb.astype(np.float32))
    return max(float(area), 0.0)


def area(poly: Polygon) -> float:
    return abs(float(cv2.contourArea(poly.astype(np.float32))))


@dataclass(frozen=True)
class Footprint:
    """Something lying on the table: ``id``, its outline (mm) and whether it is a ``stranger``
    (never picked: an obstacle only)."""

    id: str
    corners: Polygon
    stranger: bool = False

    @property
    def centre(self) -> tuple[float, float]:
        c = self.corners.mean(axis=0)
        return (float(c[0]), float(c[1]))


@dataclass(frozen=True)
class GraspChoice:
    """A free grasp's jaw axis (table degrees) and how far it is turned from the part's axis
    (``offset_deg``: 0, 180, ±step, 180 ± step ...); or, with
    ``axis_deg`` None, what blocks every grasp tried: ``blocked_by`` (a footprint's id, or
    :data:`UNSEEN`), whether that is a stranger, and a sentence saying so."""

    axis_deg: float | None
    offset_deg: float = 0.0
    blocked_by: str | None = None
    by_stranger: bool = False
    reason: str = ""

    @property
    def free(self) -> bool:
        return self.axis_deg is not None


def candidate_offsets(tolerance_deg: float, step_deg: float) -> list[float]:
    """Offsets from the part's axis, nearest first: 0, its symmetric 180, then ±step, ±2 step
    ... (each with its symmetric twin) up to ``tolerance_deg``."""
    out = [0.0, 180.0]
    k = 1
    while step_deg > 0 and k * step_deg <= tolerance_deg + 1e-9:
        for off in (k * step_deg, -k * step_deg):
            out += [off, off + 180.0]
        k += 1
    return out


def choose_grasp(
    x: float,
    y: float,
    axis_deg: float,
    width_mm: float,
    jaws: JawGeometry,
    others: Sequence[Footprint],
    *,
    tolerance_deg: float = 10.0,
    step_deg: float = 5.0,
    margin_mm: float = 0.3,
    occupied: Occupancy | None = None,
    max_occupied: float = 0.2,
    reachable: Callable[[float], bool] | None = None,
) -> GraspChoice:
    """The first free grasp of the part at (x, y) whose long axis lies at ``axis_deg``,
    ``width_mm`` across; ``others``: everything else on the table (leave out the parts it lies
    on: the jaws pass above them); ``reachable(axis)``: whether the wrist reaches that grasp."""
    inner = width_mm / 2 + margin_mm
    first_block: GraspChoice | None = None
    reach_refused = 0
    tried: dict[float, GraspChoice | None] = {}  # the footprints repeat every 180 degrees
    for off in candidate_offsets(tolerance_deg, step_deg):
        angle = axis_deg + off
        if reachable is not None and not reachable(angle):
            reach_refused += 1
            continue
        key = round(((off + 90.0) % 180.0) - 90.0, 6)
        if key not in tried:
            tried[key] = _blocker(
                x, y, angle, inner, jaws, others, margin_mm, occupied, max_occupied
            )
        block = tried[key]
        if block is None:
            return GraspChoice(angle % 360.0, off)
        first_block = first_block or block
    if first_block is None:
        return GraspChoice(None, reason="out of reach: the wrist reaches no grasp of it")
    return first_block


def _blocker(
    x: float,
    y: float,
    angle: float,
    inner: float,
    jaws: JawGeometry,
    others: Sequence[Footprint],
    margin_mm: float,
    occupied: Occupancy | None,
    max_occupied: float,
) -> GraspChoice | None:
    feet = jaws.open_footprints(x, y, angle)
    gaps = jaws.sweeps(x, y, angle, inner)
    across = np.array([-math.sin(math.radians(angle)), math.cos(math.radians(angle))])
    jaw_mid = jaws.opening_mm / 2 + jaws.thickness_mm / 2
    reach = jaws.opening_mm + jaws.thickness_mm + jaws.width_mm
    for other in others:
        cx, cy = other.centre
        size = float(np.max(np.linalg.norm(other.corners - [cx, cy], axis=1)))
        if math.hypot(cx - x, cy - y) > reach + size:
            continue
        caught = any(overlap(gap, other.corners, margin_mm) for gap in gaps)
        if not caught and any(overlap(foot, other.corners, margin_mm) for foot in feet):
            # a jaw that catches only the outer edge of a thing (its centre beyond the jaw's
            # middle) slides it aside; one that comes down on its middle stands on it
            caught = abs(float(np.dot([cx - x, cy - y], across))) < jaw_mid + margin_mm
        if caught:
            what = "a stranger" if other.stranger else "part"
            return GraspChoice(
                None,
                blocked_by=other.id,
                by_stranger=other.stranger,
                reason=f"the jaws would land on {what} {other.id}",
            )
    if occupied is not None:
        for zone in (*feet, *gaps):
            share = occupied(zone)
            if share > max_occupied:
                return GraspChoice(
                    None,
                    blocked_by=UNSEEN,
                    reason=f"something no detection explains covers {share:.0%} of a jaw's room",
                )
    return None


def lies_on(a: Footprint, b: Footprint, min_share: float = 0.12) -> bool:
    """Whether ``a`` and ``b`` overlap by more than ``min_share`` of the smaller one's area:
    more than touching, so one lies partly on the other."""
    shared = overlap_area(a.corners, b.corners)
    return shared > min_share * min(area(a.corners), area(b.corners))
