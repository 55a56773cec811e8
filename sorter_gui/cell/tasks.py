"""Detections → pick tasks: the only place pixels become table millimetres and gripper angles.

Everything goes through :class:`~sorter_gui.calibration.mapping.PlanarMapping`
(``pixel_to_table`` and ``gripper_angle``), so swapping the calibration swaps the conversion.
A detection's part is named by the detector's part names (``Detection.category`` indexes
them); its bin is looked up by that name.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace

from sorter_gui.calibration.mapping import PlanarMapping
from sorter_gui.domain.arm import Pose
from sorter_gui.vision.detection import DIRECTION_DEGREES, Detection

Point3 = tuple[float, float, float]


@dataclass(frozen=True)
class PickTask:
    """One part to move: grasp at ``pick`` (mm) with tool angle ``r`` (deg), release at ``drop``.
    ``part``: its name; ``rejected``: ``drop`` is the reject bin (the job gave up sorting it);
    ``turn_deg``: how far ``r`` is turned from across the part's axis (a grasp that clears the
    neighbours: :mod:`sorter_gui.cell.grasp_room`)."""

    id: str
    pick: Point3
    r: float
    drop: Point3
    category: int
    direction: int
    score: float
    pixel: tuple[float, float]
    detection: Detection
    part: str
    rejected: bool = False
    turn_deg: float = 0.0

    @property
    def category_name(self) -> str:
        return self.part

    def to_reject_bin(self, reject: Point3) -> PickTask:
        return replace(self, drop=tuple(float(c) for c in reject), rejected=True)  # type: ignore[arg-type]

    @property
    def pick_pose(self) -> Pose:
        return Pose(self.pick[0], self.pick[1], self.pick[2], self.r)

    @property
    def drop_pose(self) -> Pose:
        return Pose(self.drop[0], self.drop[1], self.drop[2], self.r)


def tasks_from_detections(
    detections: Sequence[Detection],
    mapping: PlanarMapping,
    bins: Mapping[str, Point3],
    grip_z_mm: float,
    id_prefix: str = "p",
    *,
    names: Sequence[str],
) -> list[PickTask]:
    """Turn detections into pick tasks, in detection order. ``names``: the detector's part
    names (what ``Detection.category`` indexes).

    Raises ``KeyError`` naming the part when ``bins`` has no bin for it, or when a detection's
    category is outside ``names``.
    """
    tasks: list[PickTask] = []
    for index, det in enumerate(detections):
        if not 0 <= det.category < len(names):
            raise KeyError(
                f"detection of part index {det.category} outside the detector's parts "
                f"({', '.join(names)})"
            )
        name = names[det.category]
        if name not in bins:
            raise KeyError(f"no bin configured for part '{name}' (bins: {sorted(bins)})")
        u, v = det.center
        x, y = (float(c) for c in mapping.pixel_to_table([(u, v)])[0])
        r = mapping.gripper_angle(u, v, det.angle_deg)
        tasks.append(
            PickTask(
                id=f"{id_prefix}{index + 1}",
                pick=(x, y, grip_z_mm),
                r=r,
                drop=tuple(float(c) for c in bins[name]),  # type: ignore[arg-type]
                category=det.category,
                direction=det.direction,
                score=det.score,
                pixel=(u, v),
                detection=det,
                part=name,
            )
        )
    return tasks


def remaining_near(
    tasks: Sequence[PickTask], remaining: Sequence[PickTask], radius_mm: float
) -> set[str]:
    """Ids of ``tasks`` that still have a part (one of ``remaining``) within ``radius_mm``."""
    still: set[str] = set()
    for task in tasks:
        for part in remaining:
            if math.dist(task.pick[:2], part.pick[:2]) <= radius_mm:
                still.add(task.id)
                break
    return still


def direction_name(direction: int) -> str:
    return f"{direction} ({DIRECTION_DEGREES[direction]}°)"
