"""Has the camera moved since calibration? The table's fiducials, seen against where the
calibration puts them.

:func:`measure_drift` finds the fixed fiducials (:mod:`sorter_gui.calibration.fiducials`) in a
frame and fits the image motion that carries the calibrated marks onto the seen ones: a shift,
or with three marks or more a shift, turn and scale (a bumped camera rarely only slides).
Marks that disagree with the others (a glint on one, clutter half over it) are dropped one at a
time while enough stay. The motion is fitted in ideal (undistorted) pixels, where a camera
that moved is a motion of the whole image. :func:`corrected_mapping` folds the measured motion
into the mapping, so a job can go on after the operator accepts the shift.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from sorter_gui.calibration.fiducials import FiducialHit, locate_fiducials
from sorter_gui.calibration.mapping import PlanarMapping, apply_homography

Point2 = tuple[float, float]


@dataclass(frozen=True)
class DriftSettings:
    """The fiducials (table mm) and how closely the camera must stay where it was calibrated.

    ``tolerance_px``: a measured shift beyond this is a camera that moved; ``search_px``: how
    far from its calibrated place a mark is looked for (three times as far when too few are
    found); ``min_marks``: marks that must agree for the check to say anything; ``agree_px``:
    a mark further than this from the fitted motion is not believed."""

    fiducials_mm: tuple[Point2, ...]
    radius_mm: float = 3.0
    tolerance_px: float = 1.0
    search_px: float = 40.0
    min_marks: int = 2
    agree_px: float = 0.8

    def __post_init__(self) -> None:
        marks = tuple((float(x), float(y)) for x, y in self.fiducials_mm)
        if not all(math.isfinite(c) for xy in marks for c in xy):
            raise ValueError(f"fiducials_mm must be finite (x, y) mm pairs, got {marks}")
        object.__setattr__(self, "fiducials_mm", marks)
        for name in ("radius_mm", "tolerance_px", "search_px", "agree_px"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"DriftSettings.{name} must be a number > 0, got {value!r}")
        if self.min_marks < 1:
            raise ValueError(f"DriftSettings.min_marks must be at least 1, got {self.min_marks}")


@dataclass(frozen=True)
class DriftReading:
    """One check of one frame. ``motion``: 3x3, a calibrated ideal pixel → where it is seen
    now; ``shift_px``: the largest image motion at any fiducial; ``shift_mm``: how far from
    the truth the calibration puts a thing seen at a fiducial; ``seen``: the indices of the
    marks the fit believed; ``sure``: enough marks agreed to say anything."""

    total: int
    seen: tuple[int, ...]
    sure: bool
    shift_px: float
    shift_mm: float
    offset_px: Point2
    rotation_deg: float
    tolerance_px: float
    seconds: float
    motion: np.ndarray = field(repr=False)

    @property
    def moved(self) -> bool:
        """The camera is further from where it was calibrated than the tolerance."""
        return self.sure and self.shift_px > self.tolerance_px

    def describe(self) -> str:
        marks = f"{len(self.seen)} of {self.total} fiducials"
        if not self.sure:
            return f"camera position not checked: {marks} seen and agreeing"
        where = f"{self.shift_px:.1f} px ({self.shift_mm:.1f} mm)"
        if self.moved:
            return f"camera moved {where} since calibration ({marks})"
        return f"camera where calibrated: {where} off, within {self.tolerance_px:g} px ({marks})"

    def to_dict(self) -> dict[str, Any]:
        return {
            "sure": self.sure,
            "moved": self.moved,
            "shift_px": round(self.shift_px, 3),
            "shift_mm": round(self.shift_mm, 3),
            "offset_px": [round(c, 3) for c in self.offset_px],
            "rotation_deg": round(self.rotation_deg, 4),
            "fiducials_seen": list(self.seen),
            "fiducials": self.total,
            "tolerance_px": self.tolerance_px,
            "ms": round(1000 * self.seconds, 2),
        }


def fiducial_pixels(mapping: PlanarMapping, fiducials_mm: Sequence[Point2]) -> np.ndarray:
    """Where the calibration puts each fiducial in the frame (observed pixels, (N, 2))."""
    return mapping.table_to_pixel(np.asarray(fiducials_mm, float).reshape(-1, 2))


def fiducial_radii_px(
    mapping: PlanarMapping, expected_px: np.ndarray, radius_mm: float
) -> list[float]:
    """How big each fiducial shows at its pixel (its black quadrants' radius, px)."""
    return [
        radius_mm / math.sqrt(abs(float(np.linalg.det(mapping.jacobian(u, v)))))
        for u, v in expected_px
    ]


def _fit(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """The 3x3 motion p → q: a similarity from three points on, a shift below."""
    zp, zq = p[:, 0] + 1j * p[:, 1], q[:, 0] + 1j * q[:, 1]
    if len(p) >= 3:
        a_mat = np.column_stack([zp, np.ones_like(zp)])
        (a, b), *_ = np.linalg.lstsq(a_mat, zq, rcond=None)
    else:
        a, b = 1.0 + 0j, complex(np.mean(zq - zp))
    return np.array([[a.real, -a.imag, b.real], [a.imag, a.real, b.imag], [0.0, 0.0, 1.0]])


def _believed(
    p: np.ndarray, q: np.ndarray, settings: DriftSettings
) -> tuple[np.ndarray, np.ndarray] | None:
    """(the motion, which marks it believes), dropping the worst mark while one disagrees and
    more than ``min_marks`` remain; None when fewer than ``min_marks`` agree."""
    keep = np.arange(len(p))
    while len(keep) >= settings.min_marks and len(keep):
        motion = _fit(p[keep], q[keep])
        misfit = np.linalg.norm(apply_homography(motion, p[keep]) - q[keep], axis=1)
        if misfit.max() <= settings.agree_px:
            return motion, keep
        if len(keep) == settings.min_marks:
            return None
        keep = np.delete(keep, int(np.argmax(misfit)))
    return None


def _seen(image: np.ndarray, expected: np.ndarray, radii: list[float], settings: DriftSettings):
    hits = locate_fiducials(image, expected, radii, settings.search_px)
    if len(hits) < settings.min_marks:  # a big bump: look further before saying nothing
        hits = locate_fiducials(image, expected, radii, 3 * settings.search_px)
    return hits


def measure_drift(
    image: np.ndarray, mapping: PlanarMapping, settings: DriftSettings
) -> DriftReading:
    """Where the fiducials are in ``image`` against where ``mapping`` puts them."""
    t0 = time.perf_counter()
    marks = np.asarray(settings.fiducials_mm, float).reshape(-1, 2)
    expected = fiducial_pixels(mapping, marks)
    hits: list[FiducialHit] = []
    if len(marks):
        hits = _seen(
            image, expected, fiducial_radii_px(mapping, expected, settings.radius_mm), settings
        )
    calibrated = apply_homography(mapping.table_to_pixel_h, marks)  # ideal pixels
    found = None
    if hits:
        observed = np.array([[h.u, h.v] for h in hits])
        if mapping.lens is not None:
            observed = mapping.lens.undistort(observed)
        index = np.array([h.index for h in hits])
        found = _believed(calibrated[index], observed, settings)
    if found is None:
        return DriftReading(
            len(marks), (), False, 0.0, 0.0, (0.0, 0.0), 0.0, settings.tolerance_px,
            time.perf_counter() - t0, np.eye(3),
        )  # fmt: skip
    motion, keep = found
    moved = apply_homography(motion, calibrated)
    shift_px = float(np.linalg.norm(moved - calibrated, axis=1).max())
    # a thing seen where a fiducial is now: where the calibration puts it, against the truth
    misplaced = apply_homography(mapping.pixel_to_table_h, moved) - marks
    centre = calibrated[index[keep]].mean(axis=0)
    offset = apply_homography(motion, centre[None, :])[0] - centre
    return DriftReading(
        total=len(marks),
        seen=tuple(int(i) for i in index[keep]),
        sure=True,
        shift_px=shift_px,
        shift_mm=float(np.linalg.norm(misplaced, axis=1).max()),
        offset_px=(float(offset[0]), float(offset[1])),
        rotation_deg=math.degrees(math.atan2(motion[1, 0], motion[0, 0])),
        tolerance_px=settings.tolerance_px,
        seconds=time.perf_counter() - t0,
        motion=motion,
    )


def corrected_mapping(mapping: PlanarMapping, reading: DriftReading) -> PlanarMapping:
    """``mapping`` for the camera as it is now: a pixel seen now is carried back to where the
    calibration saw that point of the table, then mapped as before."""
    if not reading.sure:
        raise ValueError("a drift reading that saw too few fiducials corrects nothing")
    h = mapping.pixel_to_table_h @ np.linalg.inv(reading.motion)
    return PlanarMapping(h, mapping.gripper_offset_deg, lens=mapping.lens)
