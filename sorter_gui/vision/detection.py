"""What every detector returns, and the interface it implements.

Directions are the paper's four classes, measured counter-clockwise on screen from the image's
+u axis (image v points down): 0 = horizontal, 1 = 45°, 2 = vertical, 3 = 135°.

``Detection.category`` is an index into the detector's own parts: ``detector.part_names`` (or
``detector.catalogue``, a :class:`sorter_gui.domain.catalogue.Catalogue`) turns it into a name.
``CATEGORIES`` is the paper's three parts: the default catalogue (the simulated cell's, and that
of a detector that does not say).
"""

from __future__ import annotations

import abc
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from sorter_gui.domain.angles import (
    DIRECTION_DEGREES,
    NUM_DIRECTIONS,
    axial_difference,
    direction_of_angle,
)
from sorter_gui.domain.catalogue import PAPER_PARTS, Catalogue

__all__ = [
    "CATEGORIES",
    "DIRECTION_DEGREES",
    "NUM_DIRECTIONS",
    "Detection",
    "Detector",
    "combined_label",
    "direction_of_angle",
]

#: The paper's parts: the default catalogue (not every detector's; see ``Detector.part_names``).
CATEGORIES: tuple[str, ...] = PAPER_PARTS


def combined_label(category: int, direction: int, names: Sequence[str] = CATEGORIES) -> str:
    """The paper's combined label, e.g. ``stabilivolt3`` (``partN`` for an index ``names``
    does not reach)."""
    name = names[category] if 0 <= category < len(names) else f"part{category}"
    return f"{name}{direction}"


@dataclass(frozen=True)
class Detection:
    """One part found in one image. ``box_xyxy`` in pixels; ``category`` indexes the
    detector's ``part_names`` (the paper's CATEGORIES for the shipped model);
    ``direction`` is 0..3; ``angle_deg`` the part's long axis in [0, 180), CCW on screen.

    A detector without a continuous angle leaves ``angle_deg`` out: it becomes the direction
    class's nominal angle with ``angle_confidence`` 0. ``angle_confidence`` (0..1) says how sure
    the detector is of the angle.
    """

    box_xyxy: tuple[float, float, float, float]
    category: int
    direction: int
    score: float
    angle_deg: float = None  # type: ignore[assignment]  # filled in __post_init__
    angle_confidence: float = 1.0

    def __post_init__(self) -> None:
        if self.angle_deg is None:
            object.__setattr__(self, "angle_deg", float(DIRECTION_DEGREES[self.direction]))
            object.__setattr__(self, "angle_confidence", 0.0)
        else:
            object.__setattr__(self, "angle_deg", float(self.angle_deg) % 180.0)

    @property
    def center(self) -> tuple[float, float]:
        x0, y0, x1, y1 = self.box_xyxy
        return ((x0 + x1) / 2.0, (y0 + y1) / 2.0)

    @property
    def angle_agrees_with_direction(self) -> bool:
        """The angle lies in (or within 7.5° of) its direction class's 45° sector."""
        nominal = float(DIRECTION_DEGREES[self.direction])
        return axial_difference(self.angle_deg, nominal) <= 22.5 + 7.5

    @property
    def label(self) -> str:
        """The label in the paper's catalogue; ``detector.catalogue.label(category,
        direction)`` gives it in the detector's own."""
        return combined_label(self.category, self.direction)


class Detector(abc.ABC):
    """Finds parts in a BGR uint8 (H, W, 3) image.

    ``part_names``: the parts ``Detection.category`` indexes, in class order. ``runtime``:
    what runs its network ("torch", "onnxruntime"; "" for one without a network).
    """

    name: str = "detector"
    part_names: tuple[str, ...] = CATEGORIES
    runtime: str = ""

    @property
    def catalogue(self) -> Catalogue:
        """The detector's parts as a catalogue (names, display colours, labels)."""
        return Catalogue.of(self.part_names)

    @abc.abstractmethod
    def detect(self, image: np.ndarray) -> list[Detection]: ...
