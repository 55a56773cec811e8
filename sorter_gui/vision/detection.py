"""What every detector returns, and the interface it implements.

Directions are the paper's four classes, measured counter-clockwise on screen from the image's
+u axis (image v points down): 0 = horizontal, 1 = 45°, 2 = vertical, 3 = 135°.
"""

from __future__ import annotations

import abc
from dataclasses import dataclass

import numpy as np

CATEGORIES: tuple[str, ...] = ("stabilivolt", "drcode", "inductance")
DIRECTION_DEGREES: tuple[int, ...] = (0, 45, 90, 135)
NUM_DIRECTIONS = len(DIRECTION_DEGREES)


def combined_label(category: int, direction: int) -> str:
    """The paper's 12-class label, e.g. ``stabilivolt3``."""
    return f"{CATEGORIES[category]}{direction}"


def direction_of_angle(angle_deg: float) -> int:
    """Nearest of the four direction classes for an undirected image angle (CCW on screen)."""
    return round((angle_deg % 180.0) / 45.0) % NUM_DIRECTIONS


@dataclass(frozen=True)
class Detection:
    """One part found in one image. ``box_xyxy`` in pixels; ``category`` indexes CATEGORIES;
    ``direction`` is 0..3; ``angle_deg`` is a continuous image angle when the detector has one."""

    box_xyxy: tuple[float, float, float, float]
    category: int
    direction: int
    score: float
    angle_deg: float | None = None

    @property
    def center(self) -> tuple[float, float]:
        x0, y0, x1, y1 = self.box_xyxy
        return ((x0 + x1) / 2.0, (y0 + y1) / 2.0)

    @property
    def image_angle_deg(self) -> float:
        """The continuous angle if known, else the direction class's nominal angle."""
        return (
            self.angle_deg
            if self.angle_deg is not None
            else float(DIRECTION_DEGREES[self.direction])
        )

    @property
    def label(self) -> str:
        return combined_label(self.category, self.direction)


class Detector(abc.ABC):
    """Finds parts in a BGR uint8 (H, W, 3) image."""

    name: str = "detector"

    @abc.abstractmethod
    def detect(self, image: np.ndarray) -> list[Detection]: ...
