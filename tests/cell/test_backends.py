from __future__ import annotations

import logging

import numpy as np
import pytest

from sorter_gui.cell.backends import (
    build_cell,
    describe_detector,
    force_sim,
    make_bins,
    make_detector,
    make_mapping,
)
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


def test_a_configured_calibration_file_that_is_missing_is_an_error(config, tmp_path):
    cfg = config.model_copy(update={"calibration": CalibrationConfig(file=tmp_path / "gone.json")})
    with pytest.raises(ConfigError, match=r"calibration\.file: .*gone\.json not found"):
        build_cell(cfg)


@pytest.mark.parametrize(
    ("table", "message"),
    [("hostile", "make_hostile_scene: no room for stranger"), ("apart", "could not place 200")],
)
def test_sim_parts_that_cannot_be_placed_are_a_config_error(config, message):
    cfg = config.model_copy(update={"sim": config.sim.model_copy(update={"parts": 200})})
    with pytest.raises(ConfigError, match=rf"sim\.parts = 200: .*{message}"):
        build_cell(cfg)


def _diffddet(model_path, bar=0.5):
    return AppConfig(detector=DetectorConfig(kind="diffddet", model=model_path, min_map50=bar))


def _edited(src, dst, edit):
    import torch

    payload = torch.load(src, weights_only=True)
    edit(payload)
    torch.save(payload, dst)
    return dst


@pytest.mark.parametrize(
    "edit, expected",
    [
        (lambda p: p["model_config"].update(hidden_dim=1_000_000), "model_config.hidden_dim"),
        (lambda p: p["model_config"].update(layers=[2, 2, 2, 100_000]), "model_config.layers"),
        (lambda p: p["model_config"].update(timesteps=10**12), "model_config.timesteps"),
        (
            lambda p: p["model_config"].update(
                block="bottleneck", widths=[2048] * 4, layers=[60] * 4
            ),
            "model_config describes [0-9,]+ parameters; at most",
        ),
    ],
    ids=["hidden_dim", "layers", "timesteps", "parameters"],
)
def test_a_checkpoint_asking_for_a_huge_network_is_refused_before_building(
    tmp_path, monkeypatch, edit, expected
):
    from sorter_gui.vision.diffddet.model import DiffDDet

    good = _checkpoint(tmp_path / "good.pt", 0.93)
    huge = _edited(good, tmp_path / "huge.pt", edit)
    built: list[str] = []  # the device of every network built from now on
    build = DiffDDet.__init__

    def counted(self, *args, **kwargs):
        build(self, *args, **kwargs)
        built.append(next(self.parameters()).device.type)

    monkeypatch.setattr(DiffDDet, "__init__", counted)
    with pytest.raises(ConfigError, match=rf"detector\.model: .*huge\.pt: {expected}"):
        make_detector(_diffddet(huge))
    assert set(built) <= {"meta"}  # nothing of that size was built: its shapes at most


def test_nan_weights_or_a_non_finite_recorded_map_are_refused(tmp_path):
    import torch

    good = _checkpoint(tmp_path / "good.pt", 0.93)

    def poison(payload):
        name = next(k for k, v in payload["model"].items() if v.is_floating_point())
        payload["model"][name] = torch.full_like(payload["model"][name], float("nan"))

    nan = _edited(good, tmp_path / "nan.pt", poison)
    with pytest.raises(ConfigError, match=r"nan\.pt: weights .* NaN or infinite"):
        make_detector(_diffddet(nan))
    with pytest.raises(ConfigError, match="NaN or infinite"):
        make_detector(_diffddet(nan, bar=None))  # refused with or without a quality bar
    for value in (float("nan"), float("inf"), 7.5):
        odd = _edited(
            good,
            tmp_path / "odd.pt",
            lambda p, v=value: p["meta"]["val"].update(category_direction_map50=v),
        )
        with pytest.raises(ConfigError, match="recorded validation category_direction_map50"):
            make_detector(_diffddet(odd))


def test_the_detector_in_use_is_named_with_its_model_file(tmp_path):
    good = _checkpoint(tmp_path / "good.pt", 0.93)
    weak = _checkpoint(tmp_path / "weak.pt", 0.08)
    used = AppConfig(detector=DetectorConfig(kind="diffddet", model=good, min_map50=0.5))
    # no export beside it: eager PyTorch, and the status bar says so
    assert describe_detector(make_detector(used), used) == (
        "DiffDDet good.pt (PyTorch)",
        f"DiffDDet from {good}, its network on PyTorch",
    )
    fallback = AppConfig(detector=DetectorConfig(kind="diffddet", model=weak, min_map50=0.5))
    short, full = describe_detector(make_detector(fallback), fallback)
    assert short == "classical (DiffDDet fallback)" and str(weak) in full
    classic = AppConfig(detector=DetectorConfig(kind="classic"))
    assert describe_detector(make_detector(classic), classic)[0] == "classical"
