from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from calibration_truth import grid_pixels, truth

from sorter_gui.calibration.fit import fit_planar
from sorter_gui.calibration.store import (
    ArmIdentity,
    CalibrationFileError,
    CameraIdentity,
    load_calibration,
    make_calibration,
    save_calibration,
)

CAMERA = CameraIdentity(name="sim", serial="S1", width=1280, height=1024)
ARM = ArmIdentity(name="sim")


def calibration(rng: np.random.Generator, outlier: bool = False):
    true = truth(yaw_deg=20, tilt_deg=10)
    px = grid_pixels(3, 3) + rng.normal(0, 0.5, (9, 2))
    xy = true.pixel_to_table(grid_pixels(3, 3))
    if outlier:
        xy[2] += 9.0
    return make_calibration(fit_planar(px, xy, gripper_offset_deg=7.5), CAMERA, ARM)


@pytest.mark.parametrize("suffix", [".json", ".toml"])
def test_round_trip_keeps_points_model_errors_and_identity(tmp_path: Path, rng, suffix) -> None:
    cal = calibration(rng, outlier=True)
    path = save_calibration(tmp_path / f"cal{suffix}", cal)
    back = load_calibration(path, camera=CAMERA, arm=ARM)
    assert np.allclose(back.mapping.pixel_to_table_h, cal.mapping.pixel_to_table_h)
    assert back.mapping.gripper_offset_deg == 7.5
    assert np.array_equal(back.fit.pixels, cal.fit.pixels)
    assert back.fit.outliers.tolist() == cal.fit.outliers.tolist() and back.fit.outliers[2]
    assert back.fit.rms_mm == pytest.approx(cal.fit.rms_mm)
    assert back.fit.loo_rms_mm == pytest.approx(cal.fit.loo_rms_mm)
    assert back.created == cal.created
    assert (back.camera, back.arm) == (CAMERA, ARM)
    assert list(tmp_path.iterdir()) == [path]  # no temporary file left behind


def test_a_file_for_another_camera_or_arm_is_refused(tmp_path: Path, rng) -> None:
    path = save_calibration(tmp_path / "cal.json", calibration(rng))
    with pytest.raises(CalibrationFileError, match=r"cal.json.*camera.width is 1280.*is 640"):
        load_calibration(path, camera=CameraIdentity(name="sim", width=640, height=480))
    with pytest.raises(CalibrationFileError, match=r"camera.serial is 'S1'"):
        load_calibration(path, camera=CameraIdentity(name="sim", serial="S2"))
    with pytest.raises(CalibrationFileError, match=r"arm.name is 'sim' in the file but the arm"):
        load_calibration(path, arm=ArmIdentity(name="dobot"))
    # Unknown details are not a mismatch.
    load_calibration(path, camera=CameraIdentity(name="sim"), arm=ArmIdentity())


def edit(path: Path, change) -> Path:
    doc = json.loads(path.read_text())
    change(doc)
    path.write_text(json.dumps(doc))
    return path


def _set(doc: dict, dotted: str, value) -> None:
    *parents, last = dotted.split(".")
    for key in parents:
        doc = doc[int(key)] if key.isdigit() else doc[key]
    if value is KeyError:
        del doc[last]
    else:
        doc[int(last) if last.isdigit() else last] = value


@pytest.mark.parametrize(
    ("key", "value", "message"),
    [
        ("format", "something-else", "key 'format': expected 'sorter-calibration'"),
        ("version", 7, "key 'version'"),
        ("model.pixel_to_table", [[1, 0], [0, 1]], "key 'model.pixel_to_table'.*3x3"),
        ("model.pixel_to_table", [[0, 0, 0], [0, 0, 0], [0, 0, 1]], "invertible"),
        ("model.kind", "spline", "key 'model.kind'"),
        ("model.extra", 1, "key 'model.extra'"),
        ("points", [], "key 'points'"),
        ("points.0.pixel", [1, "a"], "key 'points.0.pixel.1'"),
        ("points.3.arm", KeyError, "key 'points.3.arm'"),
        ("points.0.pixel", [5000.0, 10.0], "key 'points.0.pixel'.*inside the 1280x1024 image"),
        ("points.4.arm", [0.0, 0.0], "does not match the points and model"),
        ("errors.rms_mm", 0.0001, "key 'errors.rms_mm'.*does not match"),
        ("errors.inliers", 3, "key 'errors.inliers'"),
        ("created", "yesterday", "key 'created'"),
        ("camera", KeyError, "key 'camera'"),
    ],
)
def test_malformed_files_are_refused_naming_file_and_key(
    tmp_path: Path, rng, key: str, value, message: str
) -> None:
    path = save_calibration(tmp_path / "cal.json", calibration(rng))
    edit(path, lambda doc: _set(doc, key, value))
    with pytest.raises(CalibrationFileError, match=f"cal.json.*{message}"):
        load_calibration(path)


def test_unreadable_files_are_refused(tmp_path: Path) -> None:
    with pytest.raises(CalibrationFileError, match="not found"):
        load_calibration(tmp_path / "missing.json")
    (tmp_path / "bad.json").write_text("{not json")
    with pytest.raises(CalibrationFileError, match=r"bad.json: not valid JSON"):
        load_calibration(tmp_path / "bad.json")
    (tmp_path / "bad.toml").write_text("a = [")
    with pytest.raises(CalibrationFileError, match=r"bad.toml: not valid TOML"):
        load_calibration(tmp_path / "bad.toml")
    (tmp_path / "list.json").write_text("[1, 2]")
    with pytest.raises(CalibrationFileError, match="top level"):
        load_calibration(tmp_path / "list.json")
    (tmp_path / "nan.json").write_text('{"format": "sorter-calibration", "version": NaN}')
    with pytest.raises(CalibrationFileError, match=r"nan.json"):
        load_calibration(tmp_path / "nan.json")
