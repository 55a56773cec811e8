"""Every way out of a process holding the arm stops it first: ``sorter-arm`` and ``sorter-job``
run as real processes against the emulator (real-time motion) and are killed mid-motion with
SIGTERM, SIGHUP and SIGINT; the emulator must receive force-stop + clear and run nothing after
the motion that was running. kill -9 runs no code at all: the short queued horizon still leaves
the arm nothing but the motion it is in."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from dobot_fixtures import arm_settled
from support import wait_until

from sorter_gui.config import ArmConfig, BinConfig, save_toml
from sorter_gui.hardware.dobot import DobotEmulator
from sorter_gui.hardware.dobot import protocol as p
from sorter_gui.sim.cell_config import sim_config
from sorter_gui.sim.world import DEFAULT_BINS

C = p.Cmd
ARM_CLI = [sys.executable, "-m", "sorter_gui.hardware.dobot.cli"]
JOB_CLI = [sys.executable, "-m", "sorter_gui.cell.job_cli"]
GUI = [sys.executable, "-m", "sorter_gui.app"]
SIGNALS = [signal.SIGTERM, signal.SIGHUP, signal.SIGINT]
START_S = 60.0  # a cold Python start with numpy, OpenCV and the planner on a loaded machine


def _moving_ptp(emu: DobotEmulator) -> bool:
    return emu.is_moving and any(f.cmd == C.PTP_CMD for f in emu.received)


def _kill_mid_motion(emu: DobotEmulator, proc: subprocess.Popen[str], sig: int) -> float:
    try:
        wait_until(lambda: _moving_ptp(emu) or proc.poll() is not None, START_S, "a motion")
    except AssertionError:
        proc.kill()
        raise
    assert proc.poll() is None, proc.communicate()
    sent = time.monotonic()
    proc.send_signal(sig)
    return sent


def _assert_stopped_after(emu: DobotEmulator, sent: float) -> None:
    """Force-stop and clear arrived after the signal, the running motion was aborted, and
    nothing started once the force-stop was in."""
    arrived = [(f.key, t) for f, t in zip(emu.received, emu.received_at, strict=True) if t >= sent]
    stops = [t for key, t in arrived if key == (C.QUEUE_FORCE_STOP, 1)]
    clears = [t for key, t in arrived if key == (C.QUEUE_CLEAR, 1)]
    assert stops and clears, f"no force-stop + clear after the signal: {arrived}"
    stopped_at = stops[0]
    # the process has exited: once the arm has settled, nothing can start on it any more
    wait_until(lambda: arm_settled(emu), 10.0, "the arm to stand still")
    ran = emu.executed
    assert not [e for e in ran if e.started > stopped_at], "commands ran after the e-stop"
    cut = [e for e in ran if e.started <= sent < e.finished]
    assert len(cut) == 1 and cut[0].status == "aborted" and cut[0].cmd is C.PTP_CMD
    assert emu.queue_length == 0 and not emu.is_moving


@pytest.mark.parametrize("sig", SIGNALS, ids=lambda s: signal.Signals(s).name)
def test_sorter_arm_killed_mid_move_stops_the_arm(sig: int) -> None:
    with DobotEmulator(time_scale=1.0) as emu:
        proc = subprocess.Popen(
            [*ARM_CLI, "--port", emu.port, "move", "150", "-250", "-40"],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        sent = _kill_mid_motion(emu, proc, sig)
        _, err = proc.communicate(timeout=10)
        assert proc.returncode == 128 + sig, err
        name = signal.Signals(sig).name
        assert err.strip().splitlines()[-1] == (
            f"sorter-arm: error: interrupted by {name}: arm force-stopped and its queue cleared"
        )
        assert "Traceback" not in err
        _assert_stopped_after(emu, sent)


def _job_config(tmp_path: Path, port: str) -> Path:
    base = sim_config(tmp_path / "jobs.sqlite", parts=4)
    config = base.model_copy(
        update={
            "arm": ArmConfig(backend="dobot", port=port),
            "bins": {
                name: BinConfig(x_mm=x, y_mm=y, z_mm=z) for name, (x, y, z) in DEFAULT_BINS.items()
            },
        }
    )
    path = tmp_path / "dobot_cell.toml"
    save_toml(path, config)
    return path


def _start_job(tmp_path: Path, emu: DobotEmulator) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [*JOB_CLI, "--config", str(_job_config(tmp_path, emu.port)), "--no-records"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


@pytest.mark.parametrize("sig", SIGNALS, ids=lambda s: signal.Signals(s).name)
def test_sorter_job_killed_mid_pick_stops_the_arm(tmp_path: Path, sig: int) -> None:
    with DobotEmulator(time_scale=1.0) as emu:
        proc = _start_job(tmp_path, emu)
        sent = _kill_mid_motion(emu, proc, sig)
        out, err = proc.communicate(timeout=20)
        expected = 130 if sig == signal.SIGINT else 128 + sig
        assert proc.returncode == expected, err
        name = signal.Signals(sig).name
        assert f"sorter-job: interrupted (arm emergency-stopped): {name}" in err
        assert "Traceback" not in err and "[picking]" in out
        _assert_stopped_after(emu, sent)


def test_sorter_job_killed_with_sigkill_leaves_only_the_current_motion(tmp_path: Path) -> None:
    with DobotEmulator(time_scale=1.0) as emu:
        proc = _start_job(tmp_path, emu)
        killed = _kill_mid_motion(emu, proc, signal.SIGKILL)
        proc.communicate(timeout=20)
        assert proc.returncode == -signal.SIGKILL
        # nobody stops the arm now: the motion it was in runs to its end, then nothing moves
        # the process is gone: idle with an empty queue, nothing can start on the arm any more
        wait_until(lambda: emu.queue_length == 0 and not emu.is_moving, 10.0, "the arm idle")
        ran = emu.executed
        after = [e for e in ran if e.started > killed]
        assert not [e for e in after if e.cmd in (C.PTP_CMD, C.HOME_CMD)], after
        assert all(e.cmd in (C.GRIPPER, C.WAIT_CMD) for e in after)
        assert emu.max_motions_pending == 1
        stops = [
            t
            for f, t in zip(emu.received, emu.received_at, strict=True)
            if f.key == (C.QUEUE_FORCE_STOP, 1)
        ]
        assert not [t for t in stops if t > killed]  # no code ran: the horizon alone held it


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGHUP], ids=["SIGTERM", "SIGHUP"])
def test_sorter_gui_killed_mid_pick_stops_the_arm_and_closes(tmp_path: Path, sig: int) -> None:
    env = dict(
        os.environ,
        QT_QPA_PLATFORM="offscreen",
        XDG_CONFIG_HOME=str(tmp_path / "config"),
        XDG_STATE_HOME=str(tmp_path / "state"),
    )
    with DobotEmulator(time_scale=1.0) as emu:
        proc = subprocess.Popen(
            [*GUI, "--config", str(_job_config(tmp_path, emu.port)), "--start-job"],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env=env,
        )
        sent = _kill_mid_motion(emu, proc, sig)
        _, err = proc.communicate(timeout=30)
        assert proc.returncode == 0, err[-2000:]
        assert f"interrupted by {signal.Signals(sig).name}: stopping the arm" in err
        assert "Traceback" not in err
        _assert_stopped_after(emu, sent)
