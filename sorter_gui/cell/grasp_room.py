"""One look at the table, sorted out for grasping: which parts are free (and at which gripper
angle), which are covered by another, blocked by a neighbour or a stranger, or out of reach.

Every detection becomes an oriented footprint in table mm (its pixel box and angle give the
rectangle's length and width; through the calibration's ``pixel_to_table``). A detection below
the operating score, or of a part the cell does not sort, is a stranger: an obstacle, never a
pick. Two footprints that overlap by more than touching lie one on the other: the one the
detector is less sure of is taken to be the one underneath (partly hidden), and is ``covered``
until the upper one is gone. The frame's foreground (:meth:`ClassicDetector.foreground`) that no
detection explains is in the way too (a thing the detector missed still takes room).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any

import cv2
import numpy as np

from sorter_gui.calibration.mapping import PlanarMapping
from sorter_gui.cell.tasks import PickTask
from sorter_gui.domain.angles import wrap_degrees
from sorter_gui.domain.arm import ArmLimits, Pose
from sorter_gui.planning.grasp_clearance import (
    Footprint,
    GraspChoice,
    JawGeometry,
    Polygon,
    choose_grasp,
    lies_on,
)
from sorter_gui.vision.classic import ClassicDetector
from sorter_gui.vision.detection import Detection

WELL_POSED = 0.35  # |cos 2a| above which a box and an angle give the rectangle's sides
DEFAULT_ASPECT = 0.4  # width / length when nothing better is known
FILL_MM = 15.0  # outlines up to this size are taken to be solid things


class LeftReason:
    """Why a part is still on the table (the words the window and ``--json`` use)."""

    COVERED = "covered"
    BLOCKED = "blocked"
    STRANGER = "stranger in the way"
    OUT_OF_REACH = "out of reach"
    UNSEEN = "unseen"
    MISSED = "missed"  # grasped at, every retry, and still there


@dataclass(frozen=True)
class Stranger:
    """A detection the job never picks: below the operating score or not a part it sorts."""

    id: str
    detection: Detection
    why: str
    footprint_px: Polygon
    footprint: Footprint


@dataclass(frozen=True)
class PartRoom:
    """One part's place in the look: ``task`` (its gripper angle the chosen grasp's when free),
    ``reason`` None when free, else a :class:`LeftReason` with ``by`` (what is in the way) and
    ``detail`` (a sentence)."""

    task: PickTask
    footprint_px: Polygon
    footprint: Footprint
    reason: str | None = None
    by: str | None = None
    detail: str = ""
    overlaps: tuple[str, ...] = ()  # the detections it overlaps more than touching

    @property
    def free(self) -> bool:
        return self.reason is None


@dataclass(frozen=True)
class TableLook:
    """A look sorted out: each part's room, the strangers, the unexplained-foreground test."""

    parts: tuple[PartRoom, ...]
    strangers: tuple[Stranger, ...]
    image_size: tuple[int, int] = (0, 0)  # (width, height) px of the frame looked at
    occupied: Foreground | None = None  # the foreground no detection explains

    @property
    def free(self) -> list[PickTask]:
        return [p.task for p in self.parts if p.free]

    @property
    def deferred(self) -> list[PartRoom]:
        return [p for p in self.parts if not p.free]

    def footprints(self) -> list[Footprint]:
        return [p.footprint for p in self.parts] + [s.footprint for s in self.strangers]


def rectangle_px(det: Detection, aspect: float = DEFAULT_ASPECT) -> Polygon:
    """The detection's oriented rectangle in pixels: the sides that make its axis-aligned box at
    its angle (where that is well posed; near 45 degrees ``aspect`` = width / length is
    assumed)."""
    x0, y0, x1, y1 = det.box_xyxy
    bw, bh = x1 - x0, y1 - y0
    a = math.radians(det.angle_deg)
    c, s = abs(math.cos(a)), abs(math.sin(a))
    det2 = c * c - s * s
    if abs(det2) > WELL_POSED:
        length = (bw * c - bh * s) / det2
        width = (bh * c - bw * s) / det2
    else:
        length = (bw + bh) / ((c + s) * (1 + aspect))
        width = aspect * length
    length = max(length, 1.0)
    width = min(max(width, 0.15 * length, 1.0), length)
    u, v = det.center
    e1 = np.array([math.cos(a), -math.sin(a)])  # image v points down
    e2 = np.array([-e1[1], e1[0]])
    return np.array(
        [[u, v] + p * length / 2 * e1 + q * width / 2 * e2 for p, q in _SIGNS], dtype=np.float64
    )


_SIGNS = ((-1, -1), (1, -1), (1, 1), (-1, 1))


def sides_mm(corners: Polygon) -> tuple[float, float, float]:
    """(length, width, axis angle deg) of a (near-)rectangle's corners in mm."""
    a, b = corners[1] - corners[0], corners[3] - corners[0]
    la, lb = float(np.hypot(*a)), float(np.hypot(*b))
    long_edge = a if la >= lb else b
    angle = math.degrees(math.atan2(long_edge[1], long_edge[0])) % 180.0
    return max(la, lb), min(la, lb), angle


class Foreground:
    """The frame's foreground no detection explains, asked for polygons in table mm."""

    def __init__(
        self,
        image: np.ndarray,
        mapping: PlanarMapping,
        explained_px: Sequence[Polygon],
        grow_px: float,
        fill_px: float = 0.0,
    ) -> None:
        mask, _strength, scale = _FOREGROUND.foreground(image)
        # a small thing's outline with a hole (a nut, a washer) takes all the room inside it
        # (only small ones: a printed sheet's frame must not fill the table)
        contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
        small = [c for c in contours if max(cv2.boundingRect(c)[2:]) <= fill_px * scale]
        cv2.drawContours(mask, small, -1, 255, thickness=cv2.FILLED)
        self.scale = scale
        self.mapping = mapping
        self.mm_per_px = 0.0  # set by look_at_table
        known = np.zeros_like(mask)
        for poly in explained_px:
            cv2.fillConvexPoly(known, np.round(_grown(poly, grow_px) * scale).astype(np.int32), 255)
        self.mask = cv2.bitwise_and(mask, cv2.bitwise_not(known))

    def blobs(
        self, min_mm: float, max_mm: float, mm_per_px: float, min_side_mm: float = 0.0
    ) -> list[tuple[float, ...]]:
        """Boxes (x0, y0, x1, y1 full-frame px) of the unexplained foreground's pieces between
        ``min_mm`` and ``max_mm`` across and at least ``min_side_mm`` the other way: things on
        the table no detection saw (not a thin line: a printed or cut mat's grid)."""
        count, _labels, stats, _ = cv2.connectedComponentsWithStats(self.mask, connectivity=8)
        out = []
        for x, y, w, h, _area in stats[1:count]:
            size_mm = max(w, h) / self.scale * mm_per_px
            side_mm = min(w, h) / self.scale * mm_per_px
            if min_mm <= size_mm <= max_mm and side_mm >= min_side_mm:
                out.append(tuple(float(v) / self.scale for v in (x, y, x + w, y + h)))
        return out

    def __call__(self, poly_mm: Polygon) -> float:
        px = self.mapping.table_to_pixel(poly_mm) * self.scale
        h, w = self.mask.shape
        x0, y0 = np.floor(px.min(axis=0)).astype(int)
        x1, y1 = np.ceil(px.max(axis=0)).astype(int) + 1
        if x1 <= 0 or y1 <= 0 or x0 >= w or y0 >= h:
            return 0.0
        x0, y0 = max(x0, 0), max(y0, 0)
        roi = np.zeros((min(y1, h) - y0, min(x1, w) - x0), np.uint8)
        cv2.fillConvexPoly(roi, np.round(px - [x0, y0]).astype(np.int32), 1)
        inside = int(roi.sum())
        if inside == 0:
            return 0.0
        hits = int(
            np.count_nonzero(self.mask[y0 : y0 + roi.shape[0], x0 : x0 + roi.shape[1]][roi > 0])
        )
        return hits / inside


_FOREGROUND = ClassicDetector()


def _grown(poly: Polygon, by: float) -> Polygon:
    centre = poly.mean(axis=0)
    out = poly - centre
    norms = np.linalg.norm(out, axis=1, keepdims=True)
    return centre + out * (1 + by / np.maximum(norms, 1e-6))


@dataclass(frozen=True)
class RoomSettings:
    """How the job judges a grasp's room (``JobSettings.room``)."""

    jaws: JawGeometry
    limits: ArmLimits
    operating_score: float = 0.5
    tolerance_deg: float = 10.0
    step_deg: float = 5.0
    margin_mm: float = 0.5
    foreground: bool = True
    max_occupied: float = 0.25
    explained_grow_mm: float = 0.8

    def choose(
        self,
        x: float,
        y: float,
        axis_deg: float,
        width_mm: float,
        others: Sequence[Footprint],
        **more: Any,
    ) -> GraspChoice:
        """:func:`choose_grasp` with these jaws, tolerance, step and margin."""
        return choose_grasp(
            x,
            y,
            axis_deg,
            width_mm,
            self.jaws,
            others,
            tolerance_deg=self.tolerance_deg,
            step_deg=self.step_deg,
            margin_mm=self.margin_mm,
            **more,
        )


def look_at_table(
    tasks: Sequence[PickTask],
    strangers: Sequence[tuple[str, Detection, str]],
    image: np.ndarray | None,
    mapping: PlanarMapping,
    room: RoomSettings,
    grip_z_mm: float,
) -> TableLook:
    """Sort out one look: ``tasks`` (the parts to pick), ``strangers`` ((id, detection, why)
    of the detections never picked), the frame's ``image`` (None: no foreground test)."""
    aspect = _aspect(t.detection for t in tasks)
    part_px = [rectangle_px(t.detection, aspect) for t in tasks]
    part_fp = [
        Footprint(t.id, mapping.pixel_to_table(px)) for t, px in zip(tasks, part_px, strict=True)
    ]
    seen: list[Stranger] = []
    for sid, det, why in strangers:
        px = rectangle_px(det, aspect)
        seen.append(Stranger(sid, det, why, px, Footprint(sid, mapping.pixel_to_table(px), True)))
    occupied = None
    if room.foreground and image is not None:
        # with no part seen, the foreground still tells whether the table is really clear
        at = tasks[0].pixel if tasks else (image.shape[1] / 2, image.shape[0] / 2)
        mm_per_px = math.sqrt(abs(float(np.linalg.det(mapping.jacobian(*at)))))
        explained = [*part_px, *(s.footprint_px for s in seen)]
        grow_px = room.explained_grow_mm / max(mm_per_px, 1e-6)
        occupied = Foreground(image, mapping, explained, grow_px, FILL_MM / max(mm_per_px, 1e-6))
        occupied.mm_per_px = mm_per_px
    everything = [*part_fp, *(s.footprint for s in seen)]
    scores = {t.id: t.score for t in tasks} | {s.id: s.detection.score for s in seen}
    rooms = []
    for task, px, fp in zip(tasks, part_px, part_fp, strict=True):
        rooms.append(_room(task, px, fp, everything, scores, occupied, mapping, room, grip_z_mm))
    size = (0, 0) if image is None else (int(image.shape[1]), int(image.shape[0]))
    return TableLook(tuple(rooms), tuple(seen), size, occupied)


def _aspect(detections: object) -> float:
    ratios = []
    for det in detections:  # type: ignore[attr-defined]
        a = math.radians(det.angle_deg)
        if abs(math.cos(2 * a)) > 0.6:
            length, width, _ = sides_mm(rectangle_px(det))
            ratios.append(width / length)
    return float(np.median(ratios)) if ratios else DEFAULT_ASPECT


def _room(
    task: PickTask,
    px: Polygon,
    fp: Footprint,
    everything: Sequence[Footprint],
    scores: dict[str, float],
    occupied: Foreground | None,
    mapping: PlanarMapping,
    room: RoomSettings,
    grip_z_mm: float,
) -> PartRoom:
    x, y = task.pick[0], task.pick[1]
    if room.limits.violation(Pose(x, y, grip_z_mm)) is not None:
        return PartRoom(task, px, fp, LeftReason.OUT_OF_REACH, None, "beyond the arm's reach")
    others: list[Footprint] = []
    overlapping = tuple(o.id for o in everything if o.id != fp.id and lies_on(fp, o))
    for other in everything:
        if other.id == fp.id:
            continue
        if other.id in overlapping:
            if scores[other.id] > scores[fp.id]:  # the upper one shows more of itself
                kind = LeftReason.STRANGER if other.stranger else LeftReason.COVERED
                return PartRoom(task, px, fp, kind, other.id, f"under {other.id}", overlapping)
            continue  # it lies on that one: the jaws pass above it
        others.append(other)
    _length, width, _axis = sides_mm(fp.corners)
    table_axis = mapping.table_angle(task.pixel[0], task.pixel[1], task.detection.angle_deg)

    def reachable(angle: float) -> bool:
        r = wrap_degrees(task.r + (angle - table_axis))
        return room.limits.violation(Pose(x, y, grip_z_mm, r)) is None

    choice = room.choose(
        x,
        y,
        table_axis,
        width,
        others,
        occupied=occupied,
        max_occupied=room.max_occupied,
        reachable=reachable,
    )
    if choice.free:
        assert choice.axis_deg is not None
        turned = replace(
            task, r=wrap_degrees(task.r + choice.offset_deg), turn_deg=choice.offset_deg
        )
        return PartRoom(turned, px, fp, overlaps=overlapping)
    if choice.blocked_by is None:
        return PartRoom(task, px, fp, LeftReason.OUT_OF_REACH, None, choice.reason)
    if choice.by_stranger:
        return PartRoom(task, px, fp, LeftReason.STRANGER, choice.blocked_by, choice.reason)
    return PartRoom(task, px, fp, LeftReason.BLOCKED, choice.blocked_by, choice.reason)
