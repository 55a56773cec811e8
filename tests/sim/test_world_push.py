"""The simulated arm's closed jaws push what they slide through (singulation's physics)."""

from __future__ import annotations

import math

import pytest

from sorter_gui.domain.arm import ArmLimitError, GripperState, Pose
from sorter_gui.sim.arm import SimArm
from sorter_gui.sim.jaws import Jaws
from sorter_gui.sim.scene import SimPart, SimScene
from sorter_gui.sim.world import SimWorld

Z = -50.0  # the simulated table's height


JAWS = Jaws()


def world_with(*parts: SimPart, jaws: Jaws | None = JAWS) -> SimWorld:
    return SimWorld(SimScene(1, parts), jaws=jaws)


def part(pid: str, x: float, y: float) -> SimPart:
    return SimPart(pid, 0, x, y, 0.0, 10.0, 2.5, 2.5, 1)


def test_closed_jaws_sliding_low_push_the_part_they_meet_and_nothing_else() -> None:
    world = world_with(part("a", 220.0, 0.0), part("b", 220.0, 30.0))
    arm = SimArm(world, time_scale=0.001)
    arm.connect()
    # from behind a's end along its axis, 12 mm
    arm.push(Pose(207.0, 0.0, Z + 1.0, 0.0), Pose(219.0, 0.0, Z + 1.0, 0.0), -20.0)
    a, b = world.part("a"), world.part("b")
    front = 219.0 + 3.5  # the closed jaws' front at the end
    assert a.x_mm - 5.0 == pytest.approx(front, abs=0.6) and a.y_mm == 0.0
    assert (b.x_mm, b.y_mm) == (220.0, 30.0)
    assert world.gripper is GripperState.CLOSED and world.tool_pose.z == -20.0
    assert world.sim_truth()["grasps"]["pushes"] >= 1


def test_jaws_above_the_parts_or_open_or_without_room_push_nothing() -> None:
    world = world_with(part("a", 220.0, 0.0))
    arm = SimArm(world, time_scale=0.001)
    arm.connect()
    arm.push(Pose(207.0, 0.0, Z + 10.0, 0.0), Pose(219.0, 0.0, Z + 10.0, 0.0), -20.0)
    assert world.part("a").x_mm == 220.0  # passed above it
    no_room = world_with(part("a", 220.0, 0.0), jaws=None)
    arm = SimArm(no_room, time_scale=0.001)
    arm.connect()
    arm.push(Pose(207.0, 0.0, Z + 1.0, 0.0), Pose(219.0, 0.0, Z + 1.0, 0.0), -20.0)
    assert no_room.part("a").x_mm == 220.0


def test_a_push_out_of_reach_is_refused_before_anything_moves() -> None:
    world = world_with(part("a", 220.0, 0.0))
    arm = SimArm(world, time_scale=0.001)
    arm.connect()
    before = world.tool_pose
    with pytest.raises(ArmLimitError):
        arm.push(Pose(207.0, 0.0, Z + 1.0, 0.0), Pose(400.0, 0.0, Z + 1.0, 0.0), -20.0)
    assert world.tool_pose == before and math.isclose(world.part("a").x_mm, 220.0)
