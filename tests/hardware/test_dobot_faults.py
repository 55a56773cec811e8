"""Lossy link: with 2 % of the replies dropped and 2 % corrupted, 200 queued moves run exactly
once each, in order (checked in the emulator's own log), and no call hangs: a lost reply is
timed out and the request retried (the link's own count), never waited for."""

from __future__ import annotations

import pytest
from dobot_fixtures import make_client

from sorter_gui.domain.arm import GripperState, MoveMode, PickParams, Pose
from sorter_gui.hardware.dobot import DobotEmulator, Faults
from sorter_gui.hardware.dobot import protocol as p

TIME_SCALE = 0.01
LOSSY = Faults(drop_reply=0.02, corrupt_reply=0.02)
REQUEST_TIMEOUT_S = 0.2


def targets(count: int) -> list[Pose]:
    """Distinct consecutive targets (exact in float32) spread over the workspace."""
    return [
        Pose(180.0 + (i * 7) % 90, -60.0 + (i * 13) % 120, -30.0 + (i * 3) % 40, float(i % 9 * 5))
        for i in range(count)
    ]


@pytest.mark.parametrize("seed", [1, 2])
def test_200_queued_moves_run_exactly_once_in_order(seed: int) -> None:
    wanted = targets(200)
    with DobotEmulator(time_scale=TIME_SCALE, faults=LOSSY, seed=seed) as emu:
        arm = make_client(emu, request_timeout_s=REQUEST_TIMEOUT_S)
        arm.connect()
        try:
            for target in wanted:
                arm.queue_move(target, MoveMode.MOVJ)
            arm.wait_idle()
            garbage = arm.link.garbage_bytes
            timeouts = arm.link.timeouts
        finally:
            arm.close()
        ran = [e for e in emu.executed if e.cmd is p.Cmd.PTP_CMD]
        assert emu.replies_dropped > 0, "the fault injection did not drop anything"
        assert garbage > 0, "the fault injection did not corrupt anything"
    assert [e.target for e in ran] == wanted
    assert all(e.status == "done" for e in ran)
    assert len({e.index for e in ran}) == 200
    # every call returned (the suite's timeout is the hang guard): the lost replies were timed
    # out and their requests retried, not waited for
    assert timeouts > 0


def test_whole_cycles_and_reads_survive_the_lossy_link() -> None:
    with DobotEmulator(time_scale=TIME_SCALE, faults=LOSSY, seed=3) as emu:
        with make_client(emu, request_timeout_s=REQUEST_TIMEOUT_S) as arm:
            for i in range(8):
                arm.pick_and_place(
                    Pose(220.0 + i * 5, -40.0, -50.0, i * 20.0),
                    Pose(170.0, 150.0, -20.0, 0.0),
                    PickParams(dwell_s=0.1),
                )
                for _ in range(10):
                    assert arm.alarms() == ()
                    arm.pose()
        executed = emu.executed
    grips = [e.grip for e in executed if e.cmd is p.Cmd.GRIPPER]
    cycle = [GripperState.OPEN, GripperState.CLOSED, GripperState.OPEN, GripperState.OFF]
    assert grips == cycle * 8
    assert sum(e.cmd is p.Cmd.PTP_CMD for e in executed) == 4 * 8
