"""The calibration file: points, model, errors, when, and with which camera and arm.

JSON (``.json``, the default) or TOML (``.toml``), written atomically. Loading validates every
key, recomputes the errors from the stored points and model (a hand-edited matrix or point list
that no longer agrees is refused), and, when told which camera and arm are connected, refuses a
file made with others. Every refusal is a :class:`CalibrationFileError` naming the file, the key
and what was expected.
"""

from __future__ import annotations

import json
import logging
import tomllib
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, Literal

import numpy as np
import tomli_w
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from sorter_gui.calibration.fit import MIN_POINTS, PlanarFit, leave_one_out
from sorter_gui.calibration.lens import LensModel
from sorter_gui.calibration.mapping import PlanarMapping
from sorter_gui.config import format_validation_error
from sorter_gui.fileio import atomic_write_text, read_text

log = logging.getLogger(__name__)

FORMAT = "sorter-calibration"
VERSION = 1
# How far (mm) a stored error may be from the one recomputed on load (files keep 6 decimals).
_ERROR_TOLERANCE_MM = 1e-3


class CalibrationFileError(ValueError):
    """A calibration file that cannot be used; the message names file, key and expectation."""


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class CameraIdentity(_Strict):
    """Which camera (and at which resolution) a calibration belongs to."""

    name: str | None = Field(None, min_length=1)
    serial: str | None = None
    width: int | None = Field(None, gt=0)
    height: int | None = Field(None, gt=0)


class ArmIdentity(_Strict):
    """Which arm a calibration belongs to."""

    name: str | None = Field(None, min_length=1)
    serial: str | None = None


class LensSection(_Strict):
    camera_matrix: list[list[float]]
    dist_coeffs: list[float]
    image_size: tuple[int, int]
    rms_px: float | None = None
    views: int | None = None


class ModelSection(_Strict):
    kind: Literal["homography", "affine"]
    pixel_to_table: list[list[float]] = Field(description="3x3 pixel -> table mm homography")
    gripper_offset_deg: float = 0.0
    lens: LensSection | None = None

    @field_validator("pixel_to_table")
    @classmethod
    def _three_by_three(cls, value: list[list[float]]) -> list[list[float]]:
        if len(value) != 3 or any(len(row) != 3 for row in value):
            raise ValueError("expected a 3x3 matrix (three rows of three numbers)")
        if abs(np.linalg.det(np.asarray(value))) < 1e-12:
            raise ValueError("expected an invertible matrix (its determinant is 0)")
        return value


class ErrorSection(_Strict):
    ransac_threshold_mm: float = Field(gt=0)
    rms_mm: float = Field(ge=0)
    max_mm: float = Field(ge=0)
    loo_rms_mm: float | None = Field(None, ge=0)
    loo_max_mm: float | None = Field(None, ge=0)
    inliers: int = Field(ge=3)


class PointEntry(_Strict):
    pixel: tuple[float, float]
    arm: tuple[float, float]
    residual_mm: float = Field(ge=0)
    loo_mm: float | None = Field(None, ge=0)
    outlier: bool = False


class CalibrationDocument(_Strict):
    format: Literal["sorter-calibration"]
    version: Literal[1]
    created: datetime
    camera: CameraIdentity
    arm: ArmIdentity
    model: ModelSection
    errors: ErrorSection
    points: list[PointEntry] = Field(min_length=3)


@dataclass(frozen=True)
class Calibration:
    """A fit together with the camera and arm it was made with."""

    fit: PlanarFit
    camera: CameraIdentity
    arm: ArmIdentity
    created: datetime

    @property
    def mapping(self) -> PlanarMapping:
        return self.fit.mapping

    def mismatch(
        self, camera: CameraIdentity | None = None, arm: ArmIdentity | None = None
    ) -> str | None:
        """Say how the given camera/arm differ from the ones this was made with, or None."""
        problems = []
        if camera is not None:
            problems += _differences("camera", self.camera, camera)
        if arm is not None:
            problems += _differences("arm", self.arm, arm)
        return "; ".join(problems) or None

    def summary(self) -> str:
        cam = self.camera
        size = f" {cam.width}x{cam.height}" if cam.width and cam.height else ""
        lens = "" if self.mapping.lens is None else ", lens correction"
        return "\n".join(
            [
                f"made {self.created.isoformat(timespec='seconds')} with camera "
                f"{cam.name or '(unnamed)'}{'' if cam.serial is None else ' #' + cam.serial}"
                f"{size} and arm {self.arm.name or '(unnamed)'}"
                f"{'' if self.arm.serial is None else ' #' + self.arm.serial}{lens}",
                self.fit.summary(),
            ]
        )


def _differences(what: str, have: _Strict, given: _Strict) -> list[str]:
    out = []
    for key, expected in have.model_dump().items():
        actual = getattr(given, key)
        # Unknown on either side (None) is not a mismatch.
        if expected is not None and actual is not None and expected != actual:
            out.append(f"{what}.{key} is {expected!r} in the file but the {what} is {actual!r}")
    return out


def make_calibration(
    fit: PlanarFit,
    camera: CameraIdentity,
    arm: ArmIdentity,
    created: datetime | None = None,
) -> Calibration:
    return Calibration(fit, camera, arm, created or datetime.now(UTC))


def _opt(value: float) -> float | None:
    return None if not np.isfinite(value) else round(float(value), 6)


def to_document(cal: Calibration) -> dict[str, Any]:
    fit = cal.fit
    lens = fit.mapping.lens
    return {
        "format": FORMAT,
        "version": VERSION,
        "created": cal.created.isoformat(),
        "camera": cal.camera.model_dump(),
        "arm": cal.arm.model_dump(),
        "model": {
            "kind": fit.model,
            "pixel_to_table": fit.mapping.pixel_to_table_h.tolist(),
            "gripper_offset_deg": fit.mapping.gripper_offset_deg,
            "lens": None if lens is None else lens.to_dict(),
        },
        "errors": {
            "ransac_threshold_mm": fit.ransac_threshold_mm,
            "rms_mm": round(fit.rms_mm, 6),
            "max_mm": round(fit.max_mm, 6),
            "loo_rms_mm": None if fit.loo_rms_mm is None else round(fit.loo_rms_mm, 6),
            "loo_max_mm": None if fit.loo_max_mm is None else round(fit.loo_max_mm, 6),
            "inliers": fit.n_inliers,
        },
        "points": [
            {
                "pixel": [float(p[0]), float(p[1])],
                "arm": [float(a[0]), float(a[1])],
                "residual_mm": round(float(r), 6),
                "loo_mm": _opt(e),
                "outlier": bool(o),
            }
            for p, a, r, e, o in zip(
                fit.pixels, fit.arm, fit.residuals_mm, fit.loo_mm, fit.outliers, strict=True
            )
        ],
    }


def _drop_none(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _drop_none(v) for k, v in value.items() if v is not None}
    if isinstance(value, list):
        return [_drop_none(v) for v in value]
    return value


def save_calibration(path: str | Path, cal: Calibration) -> Path:
    """Write ``cal`` atomically, as TOML when ``path`` ends in .toml, else JSON."""
    doc = to_document(cal)
    p = Path(path)
    if p.suffix.lower() == ".toml":
        text = tomli_w.dumps(_drop_none(doc))  # TOML has no null: absent means None
    else:
        text = json.dumps(doc, indent=2) + "\n"
    atomic_write_text(p, text)
    log.info("calibration saved to %s", p)
    return p


def _read(p: Path) -> Any:
    text = read_text(p, "calibration file", CalibrationFileError)
    if p.suffix.lower() == ".toml":
        try:
            return tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise CalibrationFileError(f"{p}: not valid TOML: {exc}") from None
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise CalibrationFileError(f"{p}: not valid JSON: {exc}") from None


def parse_document(data: Any, source: str) -> Calibration:
    """Validate already-parsed file contents; ``source`` names the file in messages."""
    if not isinstance(data, dict):
        raise CalibrationFileError(f"{source}: expected a table of keys at the top level")
    if data.get("format") != FORMAT:
        raise CalibrationFileError(
            f"{source}: key 'format': expected {FORMAT!r} (is this a calibration file?), "
            f"got {data.get('format')!r}"
        )
    try:
        doc = CalibrationDocument.model_validate(data)
    except ValidationError as exc:
        raise CalibrationFileError(format_validation_error(source, exc)) from None
    return _rebuild(doc, source)


def _rebuild(doc: CalibrationDocument, source: str) -> Calibration:
    def refuse(key: str, message: str) -> CalibrationFileError:
        return CalibrationFileError(f"{source}: key '{key}': {message}")

    lens = None
    if doc.model.lens is not None:
        try:
            lens = LensModel(
                np.asarray(doc.model.lens.camera_matrix),
                np.asarray(doc.model.lens.dist_coeffs),
                doc.model.lens.image_size,
                doc.model.lens.rms_px,
                doc.model.lens.views,
            )
        except ValueError as exc:
            raise refuse("model.lens", str(exc)) from None
    h = np.asarray(doc.model.pixel_to_table, dtype=np.float64)
    if doc.model.kind == "affine" and not np.allclose(h[2] / h[2, 2], [0, 0, 1], atol=1e-12):
        raise refuse("model.pixel_to_table", "an affine model needs a last row of [0, 0, 1]")
    mapping = PlanarMapping(h, doc.model.gripper_offset_deg, lens=lens)
    pixels = np.array([p.pixel for p in doc.points], dtype=np.float64)
    arm = np.array([p.arm for p in doc.points], dtype=np.float64)
    outliers = np.array([p.outlier for p in doc.points], dtype=bool)
    need = MIN_POINTS[doc.model.kind]
    if (~outliers).sum() < need:
        raise refuse("points", f"a {doc.model.kind} needs at least {need} inlier points")
    if doc.errors.inliers != int((~outliers).sum()):
        raise refuse(
            "errors.inliers", f"expected {int((~outliers).sum())} (the points not marked outlier)"
        )
    cam = doc.camera
    if cam.width is not None and cam.height is not None:
        outside = (
            (pixels < 0).any(axis=1) | (pixels[:, 0] > cam.width) | (pixels[:, 1] > cam.height)
        )
        if outside.any():
            i = int(np.flatnonzero(outside)[0])
            raise refuse(
                f"points.{i}.pixel",
                f"expected a pixel inside the {cam.width}x{cam.height} image, "
                f"got {pixels[i].tolist()}",
            )
    residuals = np.linalg.norm(mapping.pixel_to_table(pixels) - arm, axis=1)
    src = pixels if lens is None else lens.undistort(pixels)
    loo = leave_one_out(src, arm, ~outliers, doc.model.kind)
    fit = PlanarFit(
        mapping, doc.model.kind, pixels, arm, residuals, loo, outliers,
        doc.errors.ransac_threshold_mm,
    )  # fmt: skip
    checks = [("errors.rms_mm", doc.errors.rms_mm, fit.rms_mm)]
    checks.append(("errors.max_mm", doc.errors.max_mm, fit.max_mm))
    if doc.errors.loo_rms_mm is not None and fit.loo_rms_mm is not None:
        checks.append(("errors.loo_rms_mm", doc.errors.loo_rms_mm, fit.loo_rms_mm))
    for i, point in enumerate(doc.points):
        checks.append((f"points.{i}.residual_mm", point.residual_mm, float(residuals[i])))
    for key, stored, recomputed in checks:
        if abs(stored - recomputed) > _ERROR_TOLERANCE_MM + 1e-6 * abs(recomputed):
            raise refuse(
                key,
                f"stored {stored:.4f} mm does not match the points and model "
                f"(recomputed {recomputed:.4f} mm); the file was edited or damaged",
            )
    return Calibration(fit, doc.camera, doc.arm, doc.created)


def load_calibration(
    path: str | Path,
    *,
    camera: CameraIdentity | None = None,
    arm: ArmIdentity | None = None,
) -> Calibration:
    """Read and validate a calibration file; with ``camera``/``arm``, refuse one made with
    another camera (name, serial, resolution) or arm."""
    p = Path(path)
    cal = parse_document(_read(p), str(p))
    problem = cal.mismatch(camera, arm)
    if problem is not None:
        raise CalibrationFileError(f"{p}: made for another setup: {problem}")
    return cal
