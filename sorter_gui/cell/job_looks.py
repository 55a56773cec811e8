"""A job's look at the table: one detection pass sorted into the parts to pick (free ones at a
grasp angle that clears their neighbours, the rest deferred with the reason) and the strangers
never picked; and, when the job can do no more, the list of what is left and why."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from sorter_gui.calibration.mapping import PlanarMapping
from sorter_gui.cell.grasp_room import (
    LeftReason,
    PartRoom,
    RoomSettings,
    Stranger,
    TableLook,
    look_at_table,
    rectangle_px,
    sides_mm,
)
from sorter_gui.cell.tasks import PickTask, Point3, tasks_from_detections
from sorter_gui.planning.grasp_clearance import Footprint
from sorter_gui.vision.detection import Detection

MIN_SIZED = 3  # detections of a part that set its typical size


def split_detections(
    detections: Sequence[Detection],
    names: Sequence[str],
    bins: Mapping[str, Point3],
    operating_score: float,
) -> tuple[list[Detection], list[tuple[str, Detection, str]]]:
    """(the parts to pick, the strangers as (id, detection, why)): a detection below
    ``operating_score``, of a part index outside ``names`` or of a part without a bin is a
    stranger."""
    parts: list[Detection] = []
    strangers: list[tuple[str, Detection, str]] = []
    for det in detections:
        why = ""
        if det.score < operating_score:
            why = f"score {det.score:.2f} below the operating score {operating_score:.2f}"
        elif not 0 <= det.category < len(names):
            why = f"part index {det.category} is not in the catalogue"
        elif names[det.category] not in bins:
            why = f"{names[det.category]} has no bin"
        if why:
            strangers.append((f"s{len(strangers) + 1}", det, why))
        else:
            parts.append(det)
    return parts, strangers


@dataclass
class Looker:
    """Turns a frame's detections into a :class:`TableLook` (``room`` None: every detection is
    a part and every part is free, as before the job judged room). A detection far from the
    size its part shows elsewhere on the table (tape, a coin, two parts seen as one) is a
    stranger too; the sizes are those of the job's first look with enough of each part."""

    mapping: PlanarMapping
    bins: Mapping[str, Point3]
    grip_z_mm: float
    names: tuple[str, ...]
    room: RoomSettings | None
    sizes: dict[int, tuple[float, float]] = field(default_factory=dict)

    def look(self, detections: Sequence[Detection], image: Any, prefix: str) -> TableLook:
        if self.room is None:
            tasks = self._tasks(detections, prefix)
            return TableLook(tuple(_free(t) for t in tasks), ())
        parts, strangers = split_detections(
            detections, self.names, self.bins, self.room.operating_score
        )
        parts, odd = self._sized(parts)
        strangers += [(f"s{len(strangers) + i + 1}", d, why) for i, (d, why) in enumerate(odd)]
        tasks = self._tasks(parts, prefix)
        named = [(f"{prefix}{sid}", det, why) for sid, det, why in strangers]
        return look_at_table(tasks, named, image, self.mapping, self.room, self.grip_z_mm)

    def _sized(
        self, parts: Sequence[Detection]
    ) -> tuple[list[Detection], list[tuple[Detection, str]]]:
        """(the parts of a plausible size, the others with why)."""
        measured: dict[int, list[tuple[float, float]]] = {}
        for det in parts:
            length, width, _ = sides_mm(self.mapping.pixel_to_table(rectangle_px(det)))
            measured.setdefault(det.category, []).append((length, width))
        for category, sizes in measured.items():
            if category not in self.sizes and len(sizes) >= MIN_SIZED:
                arr = np.array(sizes)
                self.sizes[category] = (float(np.median(arr[:, 0])), float(np.median(arr[:, 1])))
        keep: list[Detection] = []
        odd: list[tuple[Detection, str]] = []
        for det in parts:
            typical = self.sizes.get(det.category)
            length, width, _ = sides_mm(self.mapping.pixel_to_table(rectangle_px(det)))
            if typical is not None and (
                length > 1.6 * typical[0] or width > 1.8 * typical[1] + 1.0
            ):
                name = self.names[det.category]
                odd.append(
                    (
                        det,
                        f"{length:.0f} x {width:.0f} mm is not the size of a {name} "
                        f"(about {typical[0]:.0f} x {typical[1]:.0f} mm here)",
                    )
                )
            else:
                keep.append(det)
        return keep, odd

    def _tasks(self, detections: Sequence[Detection], prefix: str) -> list[PickTask]:
        return tasks_from_detections(
            detections, self.mapping, self.bins, self.grip_z_mm, id_prefix=prefix, names=self.names
        )


def _free(task: PickTask) -> PartRoom:
    px = rectangle_px(task.detection)
    return PartRoom(task, px, Footprint(task.id, px))


def stranger_entry(stranger: Stranger) -> dict[str, Any]:
    det = stranger.detection
    return {
        "id": stranger.id,
        "why": stranger.why,
        "score": round(det.score, 3),
        "box": [round(float(v), 1) for v in det.box_xyxy],
        "x_mm": round(stranger.footprint.centre[0], 1),
        "y_mm": round(stranger.footprint.centre[1], 1),
    }


def left_entry(room: PartRoom, reason: str | None = None) -> dict[str, Any]:
    """One part left on the table: what, where, why (``reason`` overrides the look's)."""
    t = room.task
    return {
        "id": t.id,
        "part": t.category_name,
        "reason": reason or room.reason or LeftReason.MISSED,
        "by": room.by,
        "detail": room.detail if reason is None else "",
        "x_mm": round(t.pick[0], 1),
        "y_mm": round(t.pick[1], 1),
        "pixel": [round(t.pixel[0], 1), round(t.pixel[1], 1)],
        "box": [round(float(v), 1) for v in t.detection.box_xyxy],
    }


UNSEEN_MM = (4.0, 30.0)  # the size of a thing the detector may have missed
UNSEEN_MIN_SIDE_MM = 1.2  # and its width: a thinner piece is a line of the table's surface
MOST_UNSEEN = 20


def left_parts(look: TableLook, mapping: PlanarMapping | None = None) -> list[dict[str, Any]]:
    """Every part of the last look still on the table, with its reason (``missed``: free to
    grasp, grasped at every retry and still there); with ``mapping``, each thing-sized piece of
    the foreground no detection explains too (``unseen``: the detector did not see it)."""
    out = [left_entry(p) for p in look.parts]
    occupied = look.occupied
    if mapping is None or occupied is None or not occupied.mm_per_px:
        return out
    blobs = occupied.blobs(*UNSEEN_MM, occupied.mm_per_px, UNSEEN_MIN_SIDE_MM)[:MOST_UNSEEN]
    for i, box in enumerate(blobs, start=1):
        u, v = (box[0] + box[2]) / 2, (box[1] + box[3]) / 2
        x, y = (float(c) for c in mapping.pixel_to_table([(u, v)])[0])
        out.append(
            {
                "id": f"u{i}",
                "part": "unknown",
                "reason": LeftReason.UNSEEN,
                "by": None,
                "detail": "foreground no detection explains",
                "x_mm": round(x, 1),
                "y_mm": round(y, 1),
                "pixel": [round(u, 1), round(v, 1)],
                "box": [round(b, 1) for b in box],
            }
        )
    return out
