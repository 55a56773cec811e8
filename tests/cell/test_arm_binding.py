"""A calibration file is bound to the arm's own serial number, read from the device, not to the
port it is on: accepted when the arm comes back on another port, refused on another arm (also
when the port is auto-detected), and for the simulated arm with its fixed serial number."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from sorter_gui.calibration.fit import fit_planar
from sorter_gui.calibration.store import (
    ArmIdentity,
    CameraIdentity,
    make_calibration,
    save_calibration,
)
from sorter_gui.cell.backends import build_cell, setup_identity
from sorter_gui.config import (
    AppConfig,
    ArmConfig,
    BinConfig,
    CalibrationConfig,
    ConfigError,
    save_toml,
)
from sorter_gui.domain.arm import ArmIdentityError
from sorter_gui.hardware.dobot import DobotEmulator
from sorter_gui.hardware.dobot import link as dobot_link
from sorter_gui.sim.arm import SIM_SERIAL
from sorter_gui.sim.world import DEFAULT_BINS

TIME_SCALE = 0.02


def _calibration(path: Path, parts, arm: ArmIdentity) -> Path:  # type: ignore[no-untyped-def]
    pixels = np.array([(x, y) for x in (100.0, 600.0, 1100.0) for y in (100.0, 500.0, 900.0)])
    table = parts.camera.mapping().pixel_to_table(pixels)
    camera = CameraIdentity(name="sim-camera", width=1280, height=1024)
    return save_calibration(path, make_calibration(fit_planar(pixels, table), camera, arm))


def _dobot_config(config: AppConfig, port: str | None, cal: Path) -> AppConfig:
    return config.model_copy(
        update={
            "arm": ArmConfig(backend="dobot", port=port),
            "bins": {k: BinConfig(x_mm=x, y_mm=y, z_mm=z) for k, (x, y, z) in DEFAULT_BINS.items()},
            "calibration": CalibrationConfig(file=cal),
        }
    )


def test_made_on_one_port_used_on_another_refused_on_another_arm(config, parts, tmp_path):
    with DobotEmulator(time_scale=TIME_SCALE) as first:
        cfg = _dobot_config(config, first.port, tmp_path / "none.json")
        cell = build_cell(cfg.model_copy(update={"calibration": CalibrationConfig()}))
        with cell.arm:
            _, arm_id = setup_identity(cfg, cell.camera, cell.arm)
        assert arm_id == ArmIdentity(name="dobot", serial="EMU-0001")  # not the port path
        cal = _calibration(tmp_path / "cal.json", parts, arm_id)
    with DobotEmulator(time_scale=TIME_SCALE) as same_arm_elsewhere:
        cell = build_cell(_dobot_config(config, same_arm_elsewhere.port, cal))
        with cell.arm:  # accepted: the same arm on another port
            assert cell.arm.identity().serial == "EMU-0001"
    with DobotEmulator(time_scale=TIME_SCALE, serial_number="EMU-0002") as other:
        cell = build_cell(_dobot_config(config, other.port, cal))
        with pytest.raises(ArmIdentityError) as caught:
            cell.arm.connect()
        assert str(caught.value).startswith(
            f"calibration cal.json was made with arm #EMU-0001, but the arm on {other.port} is "
            "#EMU-0002"
        )
        assert not [f for f in other.received if f.is_queued]


def test_auto_detected_arm_is_checked_too(config, parts, tmp_path, monkeypatch):
    cal = _calibration(tmp_path / "cal.json", parts, ArmIdentity(name="dobot", serial="EMU-0001"))
    with DobotEmulator(time_scale=TIME_SCALE, serial_number="EMU-0002") as other:
        # a pty has no USB id: auto-detection is shown the emulator's port as if it had one
        monkeypatch.setattr(dobot_link, "find_dobot_ports", lambda: [other.port])
        cell = build_cell(_dobot_config(config, None, cal))
        with pytest.raises(ArmIdentityError, match="is #EMU-0002"):
            cell.arm.connect()


def test_the_simulated_arm_is_bound_by_its_fixed_serial(config, parts, tmp_path):
    ours = _calibration(
        tmp_path / "ours.json", parts, ArmIdentity(name="sim-arm", serial=SIM_SERIAL)
    )
    cfg = config.model_copy(update={"calibration": CalibrationConfig(file=ours)})
    assert build_cell(cfg).mapping is not None
    theirs = _calibration(
        tmp_path / "theirs.json", parts, ArmIdentity(name="sim-arm", serial="X-9")
    )
    cfg = config.model_copy(update={"calibration": CalibrationConfig(file=theirs)})
    with pytest.raises(ConfigError, match=r"theirs\.json: made for another setup: arm\.serial"):
        build_cell(cfg)


def test_sorter_job_refuses_another_arm_in_one_line(config, parts, tmp_path):
    cal = _calibration(tmp_path / "cal.json", parts, ArmIdentity(name="dobot", serial="EMU-0001"))
    with DobotEmulator(time_scale=TIME_SCALE, serial_number="EMU-0002") as other:
        path = tmp_path / "cell.toml"
        save_toml(path, _dobot_config(config, other.port, cal))
        proc = subprocess.run(
            [
                sys.executable,
                "-m",
                "sorter_gui.cell.job_cli",
                "--config",
                str(path),
                "--no-records",
            ],
            capture_output=True,
            text=True,
            timeout=120,
        )
    assert proc.returncode == 2
    last = proc.stderr.strip().splitlines()[-1]
    assert last.startswith("sorter-job: calibration cal.json was made with arm #EMU-0001")
    assert "Traceback" not in proc.stderr
