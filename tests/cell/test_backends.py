from __future__ import annotations

import logging

import numpy as np
import pytest

from sorter_gui.cell.backends import build_cell, force_sim, make_bins, make_detector, make_mapping
from sorter_gui.config import AppConfig, BinConfig, CalibrationConfig, ConfigError, DetectorConfig
from sorter_gui.vision.classic import ClassicDetector


def test_missing_or_broken_model_falls_back_to_classic_with_a_message(tmp_path, caplog):
    missing = AppConfig(detector=DetectorConfig(kind="diffddet", model=tmp_path / "none.pt"))
    with caplog.at_level(logging.WARNING):
        assert isinstance(make_detector(missing), ClassicDetector)
    assert "none.pt not found: using the classical detector" in caplog.text
    broken = tmp_path / "broken.pt"
    broken.write_bytes(b"not a checkpoint")
    caplog.clear()
    with caplog.at_level(logging.WARNING):
        detector = make_detector(AppConfig(detector=DetectorConfig(model=broken)))
    assert isinstance(detector, ClassicDetector)
    assert "could not be loaded" in caplog.text and "broken.pt" in caplog.text


def test_sim_cell_uses_its_known_mapping_and_bins(config):
    parts = build_cell(config)
    assert parts.bins == {k: tuple(v) for k, v in parts.world.bins.items()}
    known = parts.camera.mapping()
    np.testing.assert_allclose(parts.mapping.pixel_to_table_h, known.pixel_to_table_h)


def test_configured_homography_and_bins_win(config, parts):
    h = [[0.0, -0.1, 250.0], [-0.1, 0.0, 60.0], [0.0, 0.0, 1.0]]
    cfg = config.model_copy(
        update={"calibration": CalibrationConfig(homography=h, angle_offset_deg=5.0)}
    )
    mapping = make_mapping(cfg, parts.camera, parts.arm)
    assert mapping.gripper_offset_deg == 5.0
    np.testing.assert_allclose(mapping.pixel_to_table([(0.0, 0.0)])[0], (250.0, 60.0))
    bad = config.model_copy(update={"calibration": CalibrationConfig(homography=[[0.0] * 3] * 3)})
    with pytest.raises(ConfigError, match=r"calibration\.homography"):
        make_mapping(bad, parts.camera, parts.arm)
    moved = config.model_copy(update={"bins": {"drcode": BinConfig(x_mm=150.0, y_mm=200.0)}})
    assert make_bins(moved, parts.world)["drcode"] == (150.0, 200.0, -20.0)
    with pytest.raises(ConfigError, match="no bin for"):
        make_bins(config)


def _calibration_file(path, camera_id, arm_id, parts):
    from sorter_gui.calibration.fit import fit_planar
    from sorter_gui.calibration.store import make_calibration, save_calibration

    pixels = np.array([(x, y) for x in (100.0, 600.0, 1100.0) for y in (100.0, 500.0, 900.0)])
    table = parts.camera.mapping().pixel_to_table(pixels)
    return save_calibration(path, make_calibration(fit_planar(pixels, table), camera_id, arm_id))


def test_a_calibration_file_is_used_only_with_the_camera_and_arm_it_was_made_with(
    config, parts, tmp_path
):
    from sorter_gui.calibration.store import ArmIdentity, CameraIdentity

    here = CameraIdentity(name="sim-camera", width=1280, height=1024)
    ours = _calibration_file(tmp_path / "ours.json", here, ArmIdentity(name="sim-arm"), parts)
    cfg = config.model_copy(update={"calibration": CalibrationConfig(file=ours)})
    mapping = build_cell(cfg).mapping
    np.testing.assert_allclose(
        mapping.pixel_to_table([(640.0, 512.0)]),
        parts.camera.mapping().pixel_to_table([(640.0, 512.0)]),
        atol=1e-3,
    )
    other = CameraIdentity(name="sim-camera", width=2448, height=2048)
    theirs = _calibration_file(tmp_path / "theirs.json", other, ArmIdentity(name="sim-arm"), parts)
    cfg = config.model_copy(update={"calibration": CalibrationConfig(file=theirs)})
    with pytest.raises(
        ConfigError, match=r"calibration\.file: .*theirs\.json: made for another setup.*width"
    ):
        build_cell(cfg)
    broken = tmp_path / "broken.json"
    broken.write_text("{not json")
    cfg = config.model_copy(update={"calibration": CalibrationConfig(file=broken)})
    with pytest.raises(ConfigError, match=r"calibration\.file: .*broken\.json"):
        build_cell(cfg)


def test_force_sim():
    config = force_sim(
        AppConfig.model_validate({"camera": {"backend": "basler"}, "arm": {"backend": "dobot"}})
    )
    assert config.camera.backend == "sim" and config.arm.backend == "sim"


def _checkpoint(path, map50):
    from sorter_gui.vision.diffddet.checkpoint import save_checkpoint
    from sorter_gui.vision.diffddet.config import ModelConfig
    from sorter_gui.vision.diffddet.model import DiffDDet

    meta = {} if map50 is None else {"val": {"category_direction_map50": map50}}
    return save_checkpoint(path, DiffDDet(ModelConfig(input_width=64, input_height=64)), meta)


def test_a_model_below_the_quality_bar_falls_back(tmp_path, caplog):
    from sorter_gui.vision.diffddet import DiffDDetDetector

    weak = _checkpoint(tmp_path / "weak.pt", 0.08)
    good = _checkpoint(tmp_path / "good.pt", 0.93)
    unrated = _checkpoint(tmp_path / "unrated.pt", None)

    def detector(model, bar):
        cfg = AppConfig(detector=DetectorConfig(kind="diffddet", model=model, min_map50=bar))
        return make_detector(cfg)

    with caplog.at_level(logging.WARNING):
        assert isinstance(detector(weak, 0.5), ClassicDetector)
    assert "records validation mAP50 0.080 < detector.min_map50 0.5" in caplog.text
    assert isinstance(detector(good, 0.5), DiffDDetDetector)
    assert isinstance(detector(weak, None), DiffDDetDetector)  # no bar: used as it is
    caplog.clear()
    with caplog.at_level(logging.WARNING):
        assert isinstance(detector(unrated, 0.5), ClassicDetector)
    assert "records no validation mAP50" in caplog.text
