"""The simulated table kept beside the records: written at every grasp and release, read back
on a resume, refused when it is not the table of the job being resumed."""

from __future__ import annotations

import json

import pytest

from sorter_gui.cell.records import JobRecords, RecordsError
from sorter_gui.cell.sim_table import keep_world_beside, world_path
from sorter_gui.domain.angles import gripper_r_for_part
from sorter_gui.domain.arm import GripperState, Pose
from sorter_gui.sim import SimArm, SimWorld, make_scene
from sorter_gui.sim.world import PARKED_TOOL


def _arm(world):
    arm = SimArm(world, time_scale=0.01)
    arm.connect()
    return arm


def _grasp_pose(arm, part) -> Pose:
    """Across the part, at table height, with the wrist turned within its range."""
    return arm.limits.fit_rotation(
        Pose(part.x_mm, part.y_mm, -50.0, gripper_r_for_part(part.angle_deg))
    )


def test_the_world_file_follows_every_grasp_and_release(tmp_path):
    world = SimWorld(make_scene(3, 4))
    path = tmp_path / "w.json"
    world.persist_to(path)
    assert len(json.loads(path.read_text())["table"]) == 4
    arm = _arm(world)
    part = world.parts[0]
    pick = _grasp_pose(arm, part)
    arm.move_to(Pose(pick.x, pick.y, -20.0, pick.r))
    arm.set_gripper(GripperState.OPEN)
    arm.move_to(pick)
    arm.set_gripper(GripperState.CLOSED)
    state = json.loads(path.read_text())
    assert state["held"]["id"] == part.id and len(state["table"]) == 3  # written at the grasp
    bx, by, bz = world.bin_for_category(part.category)
    arm.move_to(Pose(bx, by, bz, pick.r))
    arm.set_gripper(GripperState.OPEN)
    state = json.loads(path.read_text())
    assert state["held"] is None and [p["id"] for p in state["bins"][part.category_name]] == [
        part.id
    ]


def test_a_restored_table_puts_a_held_part_back_and_parks_the_tool(tmp_path):
    world = SimWorld(make_scene(5, 3))
    arm = _arm(world)
    part = world.parts[0]
    arm.move_to(_grasp_pose(arm, part))
    arm.set_gripper(GripperState.CLOSED)
    assert world.held is not None
    state = world.to_state()
    fresh = SimWorld(make_scene(5, 3))
    fresh.remove_part(part.id)  # whatever it held before: replaced by the saved table
    fresh.load_state(state, "saved")
    assert fresh.held is None and fresh.part(part.id).center == part.center
    assert fresh.tool_pose == PARKED_TOOL and len(fresh.parts) == 3


@pytest.mark.parametrize(
    "edit, expected",
    [
        (lambda s: s.update(format="other"), "not a simulated world state"),
        (lambda s: s.update(version=9), "state version 9"),
        (lambda s: s["table"][0].pop("x_mm"), "malformed"),
        (lambda s: s["table"][0].update(x_mm=float("nan")), "out of range"),
        (lambda s: s["bins"].pop("drcode"), "bins"),
        (lambda s: s["bins"]["drcode"].append(dict(s["table"][0])), "in two places"),
    ],
    ids=["format", "version", "missing-key", "nan", "bins", "twice"],
)
def test_a_malformed_state_is_refused_naming_it(edit, expected):
    world = SimWorld(make_scene(1, 3))
    state = world.to_state()
    edit(state)
    with pytest.raises(ValueError, match=expected):
        SimWorld(make_scene(1, 3)).load_state(state, "w.json")


def test_only_the_latest_job_can_be_resumed_on_the_simulated_cell(tmp_path):
    records = JobRecords(tmp_path / "jobs.sqlite")
    world = SimWorld(make_scene(2, 3))
    with pytest.raises(RecordsError, match="not found"):
        keep_world_beside(world, records, resume=1)
    first = records.start_job({})
    assert keep_world_beside(world, records) == world_path(records.path)
    world.remove_part(world.parts[0].id)  # what the job did, saved at once
    again = SimWorld(make_scene(2, 3))
    keep_world_beside(again, records, resume=first)
    assert len(again.parts) == 2
    records.start_job({})
    with pytest.raises(RecordsError, match=f"not of job {first}"):
        keep_world_beside(SimWorld(make_scene(2, 3)), records, resume=first)
    world_path(records.path).write_text("{broken")
    with pytest.raises(RecordsError, match="cannot read the simulated world state"):
        keep_world_beside(SimWorld(make_scene(2, 3)), records, resume=2)
