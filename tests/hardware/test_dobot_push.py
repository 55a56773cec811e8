"""The job's singulation push (``Arm.push``, built from the arm ABC's checked moves) through the
real DOBOT client against the protocol-level emulator on a pty: what the emulated arm was told
to do and did, and a push it cannot make refused before anything moves."""

from __future__ import annotations

import dobot_fixtures
import pytest

from sorter_gui.domain.arm import ArmLimitError, GripperState, Pose
from sorter_gui.hardware.dobot import DobotEmulator, DobotMagician
from sorter_gui.hardware.dobot import protocol as p

C = p.Cmd
emulator = dobot_fixtures.emulator  # the fixtures this module uses
dobot = dobot_fixtures.dobot

JUMP, MOVL = 0, 2  # the PTP modes on the wire
APPROACH_Z = -20.0
PUSH_Z = -48.0  # a little above the table (-50): the closed jaws slide what lies in the way


def queued(emulator: DobotEmulator) -> list[p.Frame]:
    """Every motion or gripper command the emulator received over the wire."""
    return [f for f in emulator.received if f.cmd in (C.PTP_CMD, C.GRIPPER)]


def test_a_push_is_a_closed_gripper_slide_along_its_path(
    emulator: DobotEmulator, dobot: DobotMagician
) -> None:
    dobot.move_to(Pose(200.0, 60.0, APPROACH_Z, 0.0))
    dobot.set_gripper(GripperState.OPEN)
    before = len(emulator.executed)
    start, end = Pose(232.0, -40.0, PUSH_Z, 30.0), Pose(246.0, -32.0, PUSH_Z, 30.0)
    dobot.push(start, end, APPROACH_Z)
    ran = emulator.executed[before:]
    assert [(e.cmd, e.mode, e.grip) for e in ran] == [
        (C.PTP_CMD, JUMP, None),  # above the start
        (C.GRIPPER, None, GripperState.CLOSED),  # closed before going down
        (C.PTP_CMD, MOVL, None),  # down to the push height
        (C.PTP_CMD, MOVL, None),  # the slide
        (C.PTP_CMD, MOVL, None),  # up
    ]
    assert all(e.status == "done" for e in ran)
    assert [e.target for e in ran if e.cmd is C.PTP_CMD] == [
        Pose(232.0, -40.0, APPROACH_Z, 30.0),
        Pose(232.0, -40.0, PUSH_Z, 30.0),
        Pose(246.0, -32.0, PUSH_Z, 30.0),
        Pose(246.0, -32.0, APPROACH_Z, 30.0),
    ]
    assert emulator.gripper is GripperState.CLOSED and emulator.pose == ran[-1].target
    # every point the arm was sent to, and the jump's lift, inside the workspace
    limits = dobot.limits
    for e in ran:
        if e.target is not None:
            assert limits.violation(e.target) is None, e.target
    assert dobot.jump_top_z(Pose(200.0, 60.0, APPROACH_Z, 0.0), ran[0].target) <= limits.max_z_mm


@pytest.mark.parametrize(
    ("start", "end", "limit"),
    [
        ((300.0, 0.0), (325.0, 0.0), "max_radius_mm"),  # the slide ends out of reach
        ((100.0, 100.0), (100.0, -100.0), "min_radius_mm"),  # both ends in reach, the path not
    ],
    ids=["end-out-of-reach", "path-through-the-base"],
)
def test_a_push_the_arm_cannot_make_is_refused_before_anything_moves(
    emulator: DobotEmulator,
    dobot: DobotMagician,
    start: tuple[float, float],
    end: tuple[float, float],
    limit: str,
) -> None:
    dobot.move_to(Pose(220.0, 0.0, APPROACH_Z, 0.0))
    dobot.set_gripper(GripperState.OPEN)
    sent, ran, pose = len(queued(emulator)), len(emulator.executed), emulator.pose
    with pytest.raises(ArmLimitError, match=limit):
        dobot.push(Pose(*start, PUSH_Z, 0.0), Pose(*end, PUSH_Z, 0.0), APPROACH_Z)
    assert len(queued(emulator)) == sent and len(emulator.executed) == ran
    assert emulator.pose == pose and emulator.gripper is GripperState.OPEN
