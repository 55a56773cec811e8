"""The table's fiducials kept out of detection: painted over before a detector sees a frame,
and a detection on one dropped, so a printed mark is never taken for a part or a stranger (by
the job, the live view or Teach's pre-labels)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from sorter_gui.calibration.drift import fiducial_pixels, fiducial_radii_px
from sorter_gui.calibration.fiducials import blank_fiducials
from sorter_gui.calibration.mapping import PlanarMapping
from sorter_gui.vision.detection import Detection

Point2 = tuple[float, float]
MARK_CLEARANCE_MM = 2.0  # a detection centred this near a mark's edge is the mark


@dataclass(frozen=True)
class FiducialMask:
    fiducials_mm: tuple[Point2, ...]
    radius_mm: float
    mapping: PlanarMapping  # where the marks show: the calibration's, or one corrected for drift

    def paint(self, image: np.ndarray) -> np.ndarray:
        """``image`` with the fiducials painted over (the same array when there are none)."""
        if not self.fiducials_mm:
            return image
        centres = fiducial_pixels(self.mapping, self.fiducials_mm)
        radii = fiducial_radii_px(self.mapping, centres, self.radius_mm)
        return blank_fiducials(image, centres, radii)

    def off_marks(self, detections: Sequence[Detection]) -> list[Detection]:
        """The detections that are not a fiducial."""
        if not self.fiducials_mm or not detections:
            return list(detections)
        reach = 1.25 * self.radius_mm + MARK_CLEARANCE_MM
        centres = self.mapping.pixel_to_table([d.center for d in detections])
        return [
            d
            for d, c in zip(detections, centres, strict=True)
            if all(math.dist((float(c[0]), float(c[1])), m) > reach for m in self.fiducials_mm)
        ]
