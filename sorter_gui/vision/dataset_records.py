"""The dataset's records: images, annotations and the arrays a training loop reads.

The format itself is described in :mod:`sorter_gui.vision.dataset`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from sorter_gui.vision.detection import CATEGORIES, direction_of_angle
from sorter_gui.vision.formats.rbox import RBox

ANNOTATIONS_FILE = "annotations.json"
#: COCO category id (1-based) for each entry of ``CATEGORIES`` (the default catalogue).
CATEGORY_IDS: tuple[int, ...] = tuple(range(1, len(CATEGORIES) + 1))
#: How far (px) a box may stick out of its image before it counts as outside (rounding slack).
BOX_SLACK_PX = 0.5
#: How far (degrees) an annotation's ``angle`` may differ from its ``rbox`` angle (rounding).
ANGLE_SLACK_DEG = 0.01


class DatasetError(ValueError):
    """A dataset that cannot be used. ``problems`` lists every problem found (the message shows
    the first few)."""

    def __init__(self, problems: Sequence[str] | str) -> None:
        self.problems: list[str] = [problems] if isinstance(problems, str) else list(problems)
        shown = self.problems[:5]
        more = len(self.problems) - len(shown)
        text = "\n".join(shown) + (f"\n(and {more} more problems)" if more > 0 else "")
        super().__init__(text)


def coco_categories(names: Sequence[str] = CATEGORIES) -> list[dict[str, Any]]:
    return [
        {"id": index + 1, "name": name, "supercategory": "component"}
        for index, name in enumerate(names)
    ]


@dataclass(frozen=True)
class ImageEntry:
    id: int
    file_name: str
    width: int
    height: int


@dataclass(frozen=True)
class Annotation:
    """One labelled part. ``bbox`` is COCO ``(x, y, w, h)`` in pixels; ``direction``, ``angle``
    and ``rbox`` are ``None`` where the label does not say (an axis-aligned label)."""

    id: int
    image_id: int
    category_id: int
    bbox: tuple[float, float, float, float]
    direction: int | None = None
    angle: float | None = None
    rbox: RBox | None = None
    difficult: bool = False

    @property
    def category(self) -> int:
        """0-based index into the dataset's ``categories`` (as in ``Detection.category``)."""
        return self.category_id - 1

    @property
    def oriented(self) -> bool:
        """The label says which way the part lies."""
        return self.direction is not None

    @property
    def box_xyxy(self) -> tuple[float, float, float, float]:
        x, y, w, h = self.bbox
        return (x, y, x + w, y + h)

    @property
    def area(self) -> float:
        return self.bbox[2] * self.bbox[3]


@dataclass(frozen=True)
class Sample:
    """One image and its labels as numpy arrays, what a training loop consumes.

    ``boxes_xyxy`` (N, 4) float32 px; ``categories`` (N,) int64, 0-based; ``directions`` (N,)
    int64 0..3, -1 where unknown; ``angles`` (N,) float32 degrees CCW on screen, NaN where
    unknown.
    """

    image_id: int
    image: np.ndarray
    boxes_xyxy: np.ndarray
    categories: np.ndarray
    directions: np.ndarray
    angles: np.ndarray

    def __post_init__(self) -> None:
        n = len(self.boxes_xyxy)
        if self.boxes_xyxy.shape != (n, 4) or not (
            len(self.categories) == len(self.directions) == len(self.angles) == n
        ):
            raise ValueError("Sample: boxes (N, 4), categories, directions, angles must agree")

    @classmethod
    def from_labels(
        cls,
        image_id: int,
        image: np.ndarray,
        boxes_xyxy: Sequence[Sequence[float]] | np.ndarray,
        categories: Sequence[int] | np.ndarray,
        directions: Sequence[int | None] | np.ndarray,
        angles: Sequence[float | None] | np.ndarray | None = None,
    ) -> Sample:
        """``None`` in ``directions`` becomes -1 and in ``angles`` NaN (unknown)."""
        boxes = np.asarray(boxes_xyxy, dtype=np.float32).reshape(-1, 4)
        if angles is None:
            angle_arr = np.full(len(boxes), np.nan, dtype=np.float32)
        else:
            angle_arr = np.array(
                [np.nan if a is None else a for a in angles], dtype=np.float32
            ).reshape(-1)
        return cls(
            image_id=image_id,
            image=image,
            boxes_xyxy=boxes,
            categories=np.asarray(categories, dtype=np.int64).reshape(-1),
            directions=np.array(
                [-1 if d is None else d for d in directions], dtype=np.int64
            ).reshape(-1),
            angles=angle_arr,
        )

    def __len__(self) -> int:
        return len(self.boxes_xyxy)


def make_annotation(
    ann_id: int,
    image_id: int,
    category_id: int,
    bbox: Sequence[float],
    *,
    direction: int | None = None,
    angle: float | None = None,
    rbox: RBox | None = None,
    difficult: bool = False,
) -> Annotation:
    """An annotation with what its labels imply filled in: the angle from the oriented box,
    the direction from the angle."""
    if angle is None and rbox is not None:
        angle = rbox.angle
    if direction is None and angle is not None:
        direction = direction_of_angle(float(angle))
    return Annotation(
        id=int(ann_id),
        image_id=int(image_id),
        category_id=int(category_id),
        bbox=tuple(float(v) for v in bbox),  # type: ignore[arg-type]
        direction=None if direction is None else int(direction),
        angle=None if angle is None else float(angle),
        rbox=rbox,
        difficult=bool(difficult),
    )
