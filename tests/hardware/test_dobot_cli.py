"""``sorter-arm`` against the emulator: JSON output, completion, exit codes and messages."""

from __future__ import annotations

import json
import os
import select
import signal
import subprocess
import sys
from pathlib import Path

import dobot_fixtures
import pytest
from dobot_fixtures import TIME_SCALE, SilentPort

from sorter_gui.domain.arm import ArmLimits, GripperState, Pose
from sorter_gui.hardware.dobot import DobotEmulator, DobotMagician, cli
from sorter_gui.hardware.dobot import protocol as p

emulator = dobot_fixtures.emulator


@pytest.fixture(autouse=True)
def _quiet_logging(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(cli, "setup_logging", lambda *a, **k: None)  # leave the root logger be


def run(port: str, *args: str) -> int:
    return cli.main(["--port", port, "--timeout", "0.2", *args])


def test_pose_prints_json(emulator: DobotEmulator, capsys: pytest.CaptureFixture[str]) -> None:
    assert run(emulator.port, "pose") == 0
    out = json.loads(capsys.readouterr().out)
    assert (out["x"], out["y"], out["z"], out["r"]) == (200.0, 0.0, 50.0, 0.0)
    assert len(out["joints"]) == 4


def test_alarms_prints_json_without_clearing_them(
    emulator: DobotEmulator, capsys: pytest.CaptureFixture[str]
) -> None:
    emulator.raise_alarm(0x11)
    assert run(emulator.port, "alarms") == 0
    out = json.loads(capsys.readouterr().out)
    assert out["alarms"] == [{"code": 17, "hex": "0x11", "name": p.alarm_name(0x11)}]
    assert emulator.alarms == (0x11,)
    assert run(emulator.port, "clear-alarms") == 0
    assert emulator.alarms == ()


def test_move_waits_for_completion(emulator: DobotEmulator) -> None:
    assert run(emulator.port, "move", "250", "40", "-10", "15", "--mode", "movl") == 0
    assert emulator.pose == Pose(250.0, 40.0, -10.0, 15.0)
    assert emulator.executed[-1].mode == p.PtpMode.MOVL_XYZ
    assert run(emulator.port, "move", "230", "-20", "0") == 0  # r left out: the one that fits
    assert emulator.pose.x == 230.0


def test_home_grip_and_estop(emulator: DobotEmulator) -> None:
    assert run(emulator.port, "home") == 0
    assert emulator.executed[-1].cmd is p.Cmd.HOME_CMD
    assert run(emulator.port, "grip", "close") == 0
    assert emulator.gripper is GripperState.CLOSED  # stays closed after the command exits
    assert run(emulator.port, "grip", "off") == 0
    assert emulator.gripper is GripperState.OFF
    assert run(emulator.port, "estop") == 0
    assert (p.Cmd.QUEUE_FORCE_STOP, 1) in [f.key for f in emulator.received]


def test_refused_target_exits_3_and_sends_nothing(
    emulator: DobotEmulator, capsys: pytest.CaptureFixture[str]
) -> None:
    assert run(emulator.port, "move", "400", "0", "0") == 3
    assert "target refused: reach radius 400.0 mm > max_radius_mm 320" in capsys.readouterr().err
    assert emulator.received == []


def test_alarm_exits_4(capsys: pytest.CaptureFixture[str]) -> None:
    with DobotEmulator(time_scale=TIME_SCALE, limits=ArmLimits(max_radius_mm=260.0)) as emu:
        assert run(emu.port, "move", "300", "0", "0") == 4
    err = capsys.readouterr().err
    assert "arm alarm: 0x11" in err and "Traceback" not in err


def test_no_arm_exits_1_with_one_line(capsys: pytest.CaptureFixture[str]) -> None:
    port = SilentPort()
    try:
        assert cli.main(["--port", port.path, "--timeout", "0.05", "pose"]) == 1
    finally:
        port.close()
    err = capsys.readouterr().err.strip()
    assert err.startswith("sorter-arm: error: no DOBOT answered on") and "\n" not in err


def test_bad_usage_exits_2() -> None:
    with pytest.raises(SystemExit) as caught:
        cli.main(["move", "x", "0", "0"])
    assert caught.value.code == 2


def test_emulate_prints_the_port_and_serves_until_interrupted() -> None:
    process = subprocess.Popen(
        [sys.executable, "-m", "sorter_gui.hardware.dobot.cli", "emulate", "--time-scale", "0.01"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert process.stdout is not None
        ready, _, _ = select.select([process.stdout], [], [], 20.0)
        assert ready, "the emulator printed no port"
        port = process.stdout.readline().strip()
        assert Path(port).exists()
        with DobotMagician(port, time_scale=0.01) as arm:
            arm.move_to(Pose(260.0, 0.0, 0.0, 0.0))
            assert arm.pose() == Pose(260.0, 0.0, 0.0, 0.0)
        process.send_signal(signal.SIGINT)
        assert process.wait(timeout=10) == 0
        assert not os.path.exists(port)  # the pty went away with the emulator
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()


def test_emulate_with_another_serial_number() -> None:
    process = subprocess.Popen(
        [*[sys.executable, "-m", "sorter_gui.hardware.dobot.cli"], "emulate", "--serial", "SN-77"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert process.stdout is not None
        ready, _, _ = select.select([process.stdout], [], [], 20.0)
        assert ready, "the emulator printed no port"
        port = process.stdout.readline().strip()
        with DobotMagician(port, clear_on_connect=False) as arm:
            assert arm.identity().serial == "SN-77"
        process.send_signal(signal.SIGTERM)
        assert process.wait(timeout=10) == 0
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()
