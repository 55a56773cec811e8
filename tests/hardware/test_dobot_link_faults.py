"""Arm faults end to end on the emulator: a link that drops, goes silent or talks garbage
mid-motion is an ``ArmLinkError``; ``reconnect()`` reopens it (on a new path too), waits for
what the arm was still running, and reports pose, alarms, gripper and whether the interrupted
operation ran to its end; an alarm mid-motion stops the arm and names its codes."""

from __future__ import annotations

import threading

import dobot_fixtures
import pytest
from dobot_fixtures import TIME_SCALE, make_client
from support import wait_until

from sorter_gui.domain.arm import (
    ArmAlarm,
    ArmIdentityError,
    ArmLinkError,
    ArmRecovery,
    GripperState,
    MoveMode,
    PickParams,
    Pose,
)
from sorter_gui.hardware.dobot import DobotEmulator, DobotMagician
from sorter_gui.hardware.dobot import protocol as p

C = p.Cmd
emulator = dobot_fixtures.emulator
LINK_LOST_S = 0.5
TARGET = Pose(300.0, 0.0, 0.0, 0.0)


@pytest.fixture
def arm(emulator: DobotEmulator) -> DobotMagician:
    client = make_client(emulator, link_lost_s=LINK_LOST_S)
    client.connect()
    client.move_to(Pose(200.0, 0.0, 0.0, 0.0), MoveMode.MOVL)
    client.set_speed(5.0)  # 100 mm: 20 s in the arm's time, 0.4 s here
    yield client
    client.close()


def _in_thread(call, *args) -> tuple[threading.Thread, list[BaseException]]:  # type: ignore[no-untyped-def]
    errors: list[BaseException] = []

    def run() -> None:
        try:
            call(*args)
        except BaseException as exc:
            errors.append(exc)

    thread = threading.Thread(target=run)
    thread.start()
    return thread, errors


def _started(emu: DobotEmulator) -> None:
    wait_until(lambda: emu.pose.x > 202.0, 20 * TIME_SCALE, "the move to start")


@pytest.mark.parametrize("fault", ["silent", "garbage"])
def test_a_link_that_goes_silent_or_talks_garbage_mid_move_is_a_link_error(
    emulator: DobotEmulator, arm: DobotMagician, fault: str
) -> None:
    mover, errors = _in_thread(arm.move_to, TARGET, MoveMode.MOVL)
    _started(emulator)
    emulator.set_link_fault(fault)  # type: ignore[arg-type]
    mover.join(LINK_LOST_S + 3.0)
    assert not mover.is_alive() and len(errors) == 1
    assert isinstance(errors[0], ArmLinkError), errors[0]
    assert "stopped answering" in str(errors[0])
    # the arm, meanwhile, finishes the motion it was running (and nothing after it)
    wait_until(lambda: not emulator.is_moving, 40 * TIME_SCALE, "the move to end")
    emulator.set_link_fault(None)
    recovery = arm.reconnect()
    assert isinstance(recovery, ArmRecovery)
    assert recovery.operation_finished and not recovery.queue_running
    assert recovery.pose == TARGET and recovery.alarms == () and recovery.serial == "EMU-0001"
    moves = [e for e in emulator.executed if e.cmd is C.PTP_CMD]
    assert [e.target for e in moves].count(TARGET) == 1  # never sent twice
    arm.set_speed(200.0)
    arm.move_to(Pose(250.0, 20.0, 0.0, 0.0))  # usable again
    assert emulator.pose == Pose(250.0, 20.0, 0.0, 0.0)


def test_a_pulled_cable_mid_cycle_then_reconnect_on_the_new_path(
    emulator: DobotEmulator, arm: DobotMagician
) -> None:
    arm.set_speed(200.0)
    params = PickParams(grip_z_mm=-50.0, approach_z_mm=-20.0, drop_z_mm=-20.0, dwell_s=2.0)
    cycle, errors = _in_thread(
        arm.pick_and_place, Pose(250.0, 60.0, -50.0, 30.0), Pose(190.0, -165.0, -20.0), params
    )
    # cut the cable while the gripper closes on the part (the first dwell has run)
    wait_until(lambda: emulator.gripper is GripperState.CLOSED, 200 * TIME_SCALE, "the grasp")
    emulator.vanish()
    cycle.join(LINK_LOST_S + 3.0)
    assert isinstance(errors[0], ArmLinkError), errors
    assert "lost the arm port" in str(errors[0]) or "stopped answering" in str(errors[0])
    new_port = emulator.reappear()
    recovery = arm.reconnect(port=new_port)
    # the cycle was cut short: its lift and the jump to the bin were never sent
    assert not recovery.operation_finished
    assert recovery.gripper is GripperState.CLOSED and recovery.pose.z == pytest.approx(-50.0)
    assert emulator.max_motions_pending == 1
    assert arm.port == new_port and arm.is_connected


def test_reconnect_refuses_another_arm(emulator: DobotEmulator, arm: DobotMagician) -> None:
    emulator.vanish()
    with DobotEmulator(time_scale=TIME_SCALE, serial_number="EMU-0002") as other:
        with pytest.raises(ArmIdentityError, match="#EMU-0002, not #EMU-0001"):
            arm.reconnect(port=other.port)
        assert not [f for f in other.received if f.is_queued]
    new_port = emulator.reappear()
    assert arm.reconnect(port=new_port).serial == "EMU-0001"


def test_reconnect_to_a_restarted_arm_sends_the_parameters_again(
    emulator: DobotEmulator, arm: DobotMagician
) -> None:
    arm.set_speed(200.0)
    arm.move_to(Pose(260.0, 0.0, 0.0, 0.0))
    emulator.vanish()
    with DobotEmulator(time_scale=TIME_SCALE) as restarted:  # same serial, index back to 0
        recovery = arm.reconnect(port=restarted.port)
        assert not recovery.operation_finished and recovery.current_index == 0
        assert restarted.motion_params.xyz_velocity == 200.0  # sent again
        assert (C.QUEUE_START, 1) in [f.key for f in restarted.received]
        arm.move_to(Pose(230.0, 10.0, 0.0, 0.0))
        assert restarted.pose == Pose(230.0, 10.0, 0.0, 0.0)
        arm.close()


def test_reconnect_while_the_arm_still_runs_waits_for_it(
    emulator: DobotEmulator, arm: DobotMagician
) -> None:
    mover, errors = _in_thread(arm.move_to, TARGET, MoveMode.MOVL)
    _started(emulator)
    emulator.vanish()
    mover.join(LINK_LOST_S + 3.0)
    assert isinstance(errors[0], ArmLinkError)
    new_port = emulator.reappear()
    assert emulator.is_moving
    recovery = arm.reconnect(port=new_port)
    assert recovery.queue_running and recovery.operation_finished
    assert recovery.pose == TARGET and not emulator.is_moving


def test_an_alarm_mid_motion_stops_the_arm_with_its_codes(
    emulator: DobotEmulator, arm: DobotMagician
) -> None:
    mover, errors = _in_thread(arm.move_to, TARGET, MoveMode.MOVL)
    _started(emulator)
    emulator.raise_alarm(0x50)  # lost step on joint 1
    mover.join(3.0)
    assert isinstance(errors[0], ArmAlarm) and errors[0].alarms == (0x50,)
    assert "0x50" in str(errors[0])
    wait_until(lambda: not emulator.is_moving, 1.0, "the arm to stop")
    stopped = emulator.pose
    assert 200.0 < stopped.x < TARGET.x
    assert emulator.executed[-1].status == "aborted" and emulator.queue_length == 0
    # the operator clears the alarm and resumes
    recovery = arm.reconnect()
    assert recovery.alarms == (0x50,) and not recovery.operation_finished
    arm.clear_alarms()
    arm.set_speed(200.0)
    arm.move_to(TARGET, MoveMode.MOVL)
    assert emulator.pose == TARGET


def test_a_short_garbage_burst_is_survived(emulator: DobotEmulator, arm: DobotMagician) -> None:
    arm.set_speed(200.0)
    emulator.set_link_fault("garbage")
    timer = threading.Timer(0.3, emulator.set_link_fault, args=(None,))  # shorter than link_lost_s
    timer.start()
    arm.move_to(Pose(260.0, 30.0, 0.0, 0.0))
    timer.join()
    assert emulator.pose == Pose(260.0, 30.0, 0.0, 0.0)
    assert arm.link.garbage_bytes > 0  # the burst hit the move, which still got there
