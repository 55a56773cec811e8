"""Safe motion on the DOBOT, through the emulator on a pty: the short queued horizon, paths
checked before anything is sent, one controller per arm, e-stops from elsewhere, and the
arm's own serial number."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading

import dobot_fixtures
import pytest
import serial
from dobot_fixtures import TIME_SCALE, make_client
from support import wait_until

from sorter_gui.domain.arm import (
    ArmIdentityError,
    ArmInfo,
    ArmInUse,
    ArmLimitError,
    ArmStopped,
    MoveMode,
    PickParams,
    Pose,
)
from sorter_gui.hardware.dobot import DobotEmulator, DobotMagician
from sorter_gui.hardware.dobot import protocol as p
from sorter_gui.hardware.port_lock import PortLock, lock_path

C = p.Cmd
emulator = dobot_fixtures.emulator
dobot = dobot_fixtures.dobot
PICK = Pose(250.0, 60.0, -50.0, 30.0)
DROP = Pose(190.0, -165.0, -20.0)
PARAMS = PickParams(grip_z_mm=-50.0, approach_z_mm=-20.0, drop_z_mm=-20.0, dwell_s=0.3)


def _motions(emu: DobotEmulator) -> list[p.Frame]:
    return [f for f in emu.received if f.cmd in (C.PTP_CMD, C.HOME_CMD)]


# --- the short horizon -------------------------------------------------------------------


def test_a_pick_cycle_never_queues_more_than_the_running_motion(
    emulator: DobotEmulator, dobot: DobotMagician
) -> None:
    dobot.pick_and_place(PICK, DROP, PARAMS)
    assert emulator.pose.x == pytest.approx(DROP.x)
    dobot.home()
    assert emulator.max_motions_pending == 1
    ran = [e for e in emulator.executed if e.cmd is C.PTP_CMD]
    assert [e.status for e in ran] == ["done"] * 4
    # every motion reached the arm only after everything queued before it had finished
    queued = [
        (f, t) for f, t in zip(emulator.received, emulator.received_at, strict=True) if f.is_queued
    ]
    finished = {e.index: e.finished for e in emulator.executed}
    for index, (frame, received) in enumerate(queued, start=1):
        if frame.cmd in (C.PTP_CMD, C.HOME_CMD):
            assert all(finished[i] <= received for i in range(1, index)), index


def test_the_whole_cycle_queued_at_once_for_comparison(emulator: DobotEmulator) -> None:
    with make_client(emulator, motion_horizon=None) as arm:
        arm.pick_and_place(PICK, DROP, PARAMS)
    assert emulator.max_motions_pending >= 3  # what a kill -9 would have left running


# --- paths checked before anything is sent -----------------------------------------------


def test_a_linear_move_through_the_base_axis_is_refused_and_nothing_is_sent(
    emulator: DobotEmulator, dobot: DobotMagician
) -> None:
    dobot.move_to(Pose(200.0, 0.0, 0.0, 0.0), MoveMode.MOVL)
    sent = len(emulator.received)
    with pytest.raises(ArmLimitError, match=r"passes 5\.0 mm from the base axis"):
        dobot.move_to(Pose(-200.0, 10.0, 0.0, 177.0), MoveMode.MOVL)
    with pytest.raises(ArmLimitError, match=r"passes 100\.0 mm from the base axis"):
        dobot.queue_move(Pose(100.0, 150.0, 0.0, 56.0), MoveMode.MOVL)  # from (200, 0) fine...
        dobot.wait_idle()
        dobot.queue_move(Pose(100.0, -150.0, 0.0, -56.0), MoveMode.MOVL)  # ...this one not
    refused = [f for f in emulator.received[sent:] if f.cmd == C.PTP_CMD]
    assert len(refused) == 1  # only the first, legal, leg
    assert emulator.pose == Pose(100.0, 150.0, 0.0, 56.0)


def test_a_jump_is_refused_when_its_lift_leaves_the_z_range(emulator: DobotEmulator) -> None:
    with make_client(emulator, jump_height_mm=50.0, z_limit_mm=200.0) as arm:
        arm.move_to(Pose(220.0, 0.0, 110.0, 0.0), MoveMode.MOVL)
        sent = len(_motions(emulator))
        with pytest.raises(ArmLimitError, match=r"jump lift at z 160.0 mm"):
            arm.move_to(Pose(260.0, 0.0, 100.0, 0.0), MoveMode.JUMP)
        with pytest.raises(ArmLimitError, match=r"jump lift"):
            arm.pick_and_place(PICK, DROP, PickParams(approach_z_mm=120.0))
        assert len(_motions(emulator)) == sent


def test_a_non_finite_target_is_refused_everywhere(
    emulator: DobotEmulator, dobot: DobotMagician
) -> None:
    sent = len(emulator.received)
    for bad in (float("nan"), float("inf")):
        with pytest.raises(ArmLimitError, match="finite"):
            dobot.move_to(Pose(200.0, bad, 0.0, 0.0), MoveMode.MOVL)
        with pytest.raises(ArmLimitError, match="finite"):
            dobot.pick_and_place(Pose(bad, 0.0, -50.0, 0.0), DROP, PARAMS)
        with pytest.raises(ArmLimitError, match="dwell_s"):
            dobot.pick_and_place(PICK, DROP, PickParams(dwell_s=bad))
    with pytest.raises(ValueError, match="time_scale"):
        DobotMagician(emulator.port, time_scale=float("inf"))
    assert len(emulator.received) == sent


# --- one controller per arm --------------------------------------------------------------


def test_a_second_client_is_refused_naming_the_holder(
    emulator: DobotEmulator, dobot: DobotMagician
) -> None:
    sent = len(emulator.received)
    other = make_client(emulator, program="other-tool")
    with pytest.raises(ArmInUse) as caught:
        other.connect()
    program = PortLock(emulator.port).program  # the name this process writes in its lock
    assert str(caught.value) == f"arm on {emulator.port} is in use by {program} (pid {os.getpid()})"
    assert len(emulator.received) == sent  # the second client sent nothing
    dobot.close()
    with other:  # free again once the first one closed
        assert other.is_connected


def test_a_second_program_is_refused_and_never_moves_the_arm(emulator: DobotEmulator) -> None:
    with make_client(emulator, program="sorter-job") as holder:
        holder.move_to(Pose(220.0, 0.0, 0.0, 0.0))
        sent = len(emulator.received)
        cli = [sys.executable, "-m", "sorter_gui.hardware.dobot.cli", "--port", emulator.port]
        proc = subprocess.run(
            [*cli, "move", "250", "40", "-10"], capture_output=True, text=True, timeout=60
        )
        assert proc.returncode == 1
        # the first line says where the log file is; the refusal is the last
        assert proc.stderr.strip().splitlines()[-1] == (
            f"sorter-arm: error: arm on {emulator.port} is in use by sorter-job (pid {os.getpid()})"
        )
        assert len(emulator.received) == sent
        assert emulator.pose == Pose(220.0, 0.0, 0.0, 0.0)


def test_a_stale_lock_of_a_dead_process_is_taken_over(
    emulator: DobotEmulator, caplog: pytest.LogCaptureFixture
) -> None:
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], text=True,
                          capture_output=True, check=True)  # fmt: skip
    pid = int(dead.stdout)
    lock_path(emulator.port).write_text(json.dumps({"program": "sorter-gui", "pid": pid}))
    with caplog.at_level("INFO"), make_client(emulator) as arm:
        assert arm.is_connected
    assert f"stale lock of sorter-gui (pid {pid}" in caplog.text


def test_a_program_holding_the_port_without_our_lock_is_still_refused(
    emulator: DobotEmulator,
) -> None:
    foreign = serial.Serial(emulator.port, exclusive=True)  # e.g. another pyserial tool
    try:
        with pytest.raises(ArmInUse, match=f"arm on {emulator.port} is in use by another program"):
            make_client(emulator).connect()
    finally:
        foreign.close()
    assert emulator.received == []


# --- e-stops from elsewhere --------------------------------------------------------------


def _long_move(
    arm: DobotMagician, speed_mm_s: float
) -> tuple[threading.Thread, list[BaseException]]:
    arm.move_to(Pose(200.0, 0.0, 0.0, 0.0), MoveMode.MOVL)
    arm.set_speed(speed_mm_s)  # 100 mm
    errors: list[BaseException] = []

    def move() -> None:
        try:
            arm.move_to(Pose(300.0, 0.0, 0.0, 0.0), MoveMode.MOVL)
        except BaseException as exc:
            errors.append(exc)

    mover = threading.Thread(target=move)
    mover.start()
    return mover, errors


def test_a_queue_cleared_by_another_client_is_an_estop_not_a_timeout(
    emulator: DobotEmulator, dobot: DobotMagician
) -> None:
    mover, errors = _long_move(dobot, 2.0)  # 50 s in the arm's time, 1 s here
    wait_until(lambda: emulator.pose.x > 205.0, 50 * TIME_SCALE, "the long move to start")
    emulator.stop_from_elsewhere()
    mover.join(10.0)  # a hang guard only
    # seen as a stop, not as a wait that timed out
    assert not mover.is_alive() and len(errors) == 1
    assert isinstance(errors[0], ArmStopped), errors[0]
    assert "stopped or cleared from elsewhere" in str(errors[0])
    dobot.set_speed(200.0)
    dobot.move_to(Pose(250.0, 0.0, 0.0, 0.0))  # and the arm is usable again
    assert emulator.pose == Pose(250.0, 0.0, 0.0, 0.0)


def test_sorter_arm_estop_reaches_an_arm_another_program_holds() -> None:
    with (
        DobotEmulator(time_scale=1.0) as emu,  # real time: the move outlasts a process start
        make_client(emu, program="sorter-job") as holder,
    ):
        mover, errors = _long_move(holder, 5.0)  # 20 s
        wait_until(lambda: emu.pose.x > 201.0, 5.0, "the long move to start")
        cli = [sys.executable, "-m", "sorter_gui.hardware.dobot.cli", "--port", emu.port]
        proc = subprocess.run([*cli, "estop"], capture_output=True, text=True, timeout=60)
        assert proc.returncode == 0, proc.stderr
        assert f"held by sorter-job (pid {os.getpid()})" in proc.stdout
        mover.join(holder.stall_s + 5.0)
        assert isinstance(errors[0], ArmStopped), errors
        assert "from elsewhere" in str(errors[0])
        assert emu.executed[-1].status == "aborted" and not emu.is_moving
        assert emu.pose.x < 299.0


# --- the arm's own identity --------------------------------------------------------------


def test_identity_is_the_serial_number_the_arm_reports(dobot: DobotMagician) -> None:
    assert dobot.identity() == ArmInfo("Dobot Magician (emulated)", "EMU-0001", "3.7.0")


def test_an_arm_with_another_serial_number_is_refused_at_connect() -> None:
    with DobotEmulator(time_scale=TIME_SCALE, serial_number="EMU-0002") as other:
        arm = make_client(other)
        arm.expect_serial("EMU-0001", by="calibration cal.json")
        with pytest.raises(ArmIdentityError) as caught:
            arm.connect()
        assert str(caught.value).startswith(
            f"calibration cal.json was made with arm #EMU-0001, but the arm on {other.port} "
            "is #EMU-0002"
        )
        assert not arm.is_connected
        assert not [f for f in other.received if f.is_queued]  # nothing queued, nothing moved
        arm.expect_serial("EMU-0002")
        with arm:
            assert arm.identity().serial == "EMU-0002"


def test_close_with_commands_still_running_stops_them(emulator: DobotEmulator) -> None:
    arm = make_client(emulator)
    arm.connect()
    arm.set_speed(10.0)
    arm.queue_move(Pose(300.0, 0.0, 50.0, 0.0), MoveMode.MOVL)  # 10 s in the arm's time
    wait_until(lambda: emulator.is_moving, 1.0, "the move to start")
    arm.close()
    wait_until(lambda: not emulator.is_moving, 1.0, "the arm to stop")
    assert emulator.executed[-1].status == "aborted"
    assert (C.QUEUE_FORCE_STOP, 1) in [f.key for f in emulator.received]
