"""A push that separates a cluster: the closed jaws come down behind a blocked part and slide it
along the table, away from what blocks it.

:func:`plan_push` tries directions all round the part and a few travels; a push is possible
where the closed jaws' whole sweep (their start included) touches nothing but the part, and the
part's new place is clear of everything else. Of the possible pushes it prefers one after which
the part has a free grasp (``frees``), then the shortest travel, then the most room around the
part's new place. Pure geometry in table mm, like :mod:`~sorter_gui.planning.grasp_clearance`.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from sorter_gui.planning.grasp_clearance import (
    Footprint,
    JawGeometry,
    Polygon,
    overlap,
    separation_mm,
)

START_GAP_MM = 1.5  # the closed jaws come down this far behind the part
# the jaws' line off the part's centre (mm, across the push): off-centre pushes reach a part
# whose neighbour lies along the jaws' path
LATERAL_MM = (0.0, -1.5, 1.5, -3.0, 3.0)


@dataclass(frozen=True)
class Push:
    """Slide ``part_id`` by moving the closed jaws from ``start`` to ``end`` (table mm) with
    their axis at ``axis_deg`` (along the travel); the part ends about ``moved_mm`` further,
    its centre from ``part_from`` to ``part_at``."""

    part_id: str
    start: tuple[float, float]
    end: tuple[float, float]
    axis_deg: float
    moved_mm: float
    frees: bool
    room_mm: float
    part_at: tuple[float, float] = (0.0, 0.0)  # where the part's centre should end (mm)
    part_from: tuple[float, float] = (0.0, 0.0)  # where it is now


def swept(jaws: JawGeometry, start: np.ndarray, end: np.ndarray, axis_deg: float) -> Polygon:
    """The convex area the closed jaws cover sliding from ``start`` to ``end``."""
    corners = np.vstack(
        [
            jaws.closed_footprint(float(start[0]), float(start[1]), axis_deg),
            jaws.closed_footprint(float(end[0]), float(end[1]), axis_deg),
        ]
    )
    hull = cv2.convexHull(corners.astype(np.float32)).reshape(-1, 2)
    return hull.astype(np.float64)


def gap_mm(pa: Polygon, pb: Polygon) -> float:
    """A lower bound on the distance between two convex polygons (0 when they overlap)."""
    return max(0.0, separation_mm(pa, pb))


def _near(footprint: Footprint, centre: np.ndarray, reach: float) -> bool:
    radius = float(
        np.max(np.linalg.norm(footprint.corners - footprint.corners.mean(axis=0), axis=1))
    )
    return float(np.linalg.norm(footprint.corners.mean(axis=0) - centre)) <= reach + radius


def plan_push(
    target: Footprint,
    others: Sequence[Footprint],
    jaws: JawGeometry,
    *,
    travels_mm: Sequence[float] = (10.0, 16.0, 22.0),
    step_deg: float = 15.0,
    margin_mm: float = 0.5,
    reachable: Callable[[tuple[float, float], tuple[float, float], float], bool] | None = None,
    frees: Callable[[Footprint], bool] | None = None,
    inside: Callable[[Footprint], bool] | None = None,
    clear: Callable[[Polygon], bool] | None = None,
) -> Push | None:
    """The best push of ``target`` clear of ``others``, or None when no push is possible;
    ``inside(moved)``: whether the part's new place is somewhere it may go (in view);
    ``clear(area)``: whether nothing unseen lies in an area (the jaws' path, the new place)."""
    centre = target.corners.mean(axis=0)
    depth = jaws.width_mm  # the closed jaws' extent along their axis, the travel
    # only what the jaws' sweep or the part's new place can come near (the tests are costly)
    size = float(np.max(np.linalg.norm(target.corners - centre, axis=1)))
    reach = size + depth + START_GAP_MM + max(travels_mm, default=0.0) + max(LATERAL_MM) + 2.0
    others = [o for o in others if _near(o, centre, reach + margin_mm)]
    best: tuple[tuple[bool, float, float], Push] | None = None
    for k, side in itertools.product(range(round(360.0 / step_deg)), LATERAL_MM):
        angle = k * step_deg
        d = np.array([math.cos(math.radians(angle)), math.sin(math.radians(angle))])
        back = -float(np.min((target.corners - centre) @ d))
        start = centre + np.array([-d[1], d[0]]) * side - d * (back + depth / 2 + START_GAP_MM)
        for travel in travels_mm:
            end = start + d * (START_GAP_MM + travel)
            path = swept(jaws, start, end, angle)
            if any(overlap(path, o.corners, margin_mm) for o in others):
                break  # a longer travel sweeps more
            if not overlap(path, target.corners):
                break  # the jaws pass beside the part
            landing = jaws.closed_footprint(float(start[0]), float(start[1]), angle)
            if clear is not None and not (
                clear(landing) and clear(path) and clear(target.corners + d * travel)
            ):
                break
            moved = Footprint(target.id, target.corners + d * travel, target.stranger)
            room = min((gap_mm(moved.corners, o.corners) for o in others), default=99.0)
            if room <= margin_mm or (inside is not None and not inside(moved)):
                continue
            s, e = (float(start[0]), float(start[1])), (float(end[0]), float(end[1]))
            if reachable is not None and not reachable(s, e, angle):
                continue
            if best is not None and (True, -travel, room) <= best[0]:
                continue  # freeing the part or not, it would not beat the best one
            freed = frees(moved) if frees is not None else True
            push = Push(target.id, s, e, angle, travel, freed, room, moved.centre, target.centre)
            key = (freed, -travel, room)
            if best is None or key > best[0]:
                best = (key, push)
    return None if best is None else best[1]
