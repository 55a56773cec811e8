"""The coping job against the simulated table's own truth: it looks with the arm out of the
camera's view, counts a part's pushes where they moved it from or to, and a miss never leaves
two overlapping parts each taken to lie under the other."""

from __future__ import annotations

import math
from pathlib import Path

from support import run_sort_job

from sorter_gui.cell.backends import CellParts, build_cell
from sorter_gui.cell.grasp_room import PartRoom
from sorter_gui.cell.grasp_room import TableLook as JobLook
from sorter_gui.cell.job import SortJob
from sorter_gui.cell.job_cli import DirectArm
from sorter_gui.cell.job_looks import Looker
from sorter_gui.cell.job_singulate import Singulator
from sorter_gui.domain.arm import Pose
from sorter_gui.sim.cell_config import sim_config
from sorter_gui.sim.hostile import TableLook
from sorter_gui.sim.looks import LOOK_NAMES
from sorter_gui.sim.scene import SimPart, SimScene, make_scene
from sorter_gui.vision.detection import Detection


def cell_with(tmp_path: Path, scene: SimScene, **job: object) -> CellParts:
    config = sim_config(tmp_path / "jobs.sqlite", time_scale=0.01)
    config = config.model_copy(
        update={
            "sim": config.sim.model_copy(update={"fingers": True}),
            "job": config.job.model_copy(update=job),
        }
    )
    cell = build_cell(config)
    assert cell.world is not None
    cell.world.load_scene(scene)
    return cell


def truth_detections(cell: CellParts, scores: dict[str, float]) -> list[Detection]:
    """The camera's ground-truth labels (visible extent) as detections; ``scores`` by part id
    (the label's part is the one whose centre is nearest the box's)."""
    names = cell.detector.part_names
    world = cell.world
    assert world is not None
    out = []
    for lab in cell.camera.annotations():
        x, y, w, h = lab.bbox_xywh
        cx, cy = cell.mapping.pixel_to_table([(x + w / 2, y + h / 2)])[0]
        seen = min(world.parts, key=lambda p: math.hypot(p.x_mm - cx, p.y_mm - cy))
        category = names.index(LOOK_NAMES[lab.category])
        box = (x, y, x + w, y + h)
        out.append(Detection(box, category, lab.direction, scores[seen.id], lab.angle_deg))
    return out


def table_look(cell: CellParts, scores: dict[str, float]) -> JobLook:
    """The job's look at one frame, the detections the camera's truth."""
    settings = cell.job_settings()
    looker = Looker(
        settings.mapping, settings.bins, settings.grip_z_mm, settings.part_names, settings.room
    )
    cell.camera.open()
    try:
        image = cell.camera.grab().image
    finally:
        cell.camera.close()
    return looker.look(truth_detections(cell, scores), image, "p")


def look_at(cell: CellParts, scores: dict[str, float]) -> dict[str, PartRoom]:
    """{sim part id: the job's room for it} from one frame."""
    look = table_look(cell, scores)
    world = cell.world
    assert world is not None
    rooms = {}
    for room in look.parts:
        x, y = room.task.pick[:2]
        seen = min(world.parts, key=lambda p: math.hypot(p.x_mm - x, p.y_mm - y))
        rooms[seen.id] = room
    return rooms


def sim_reasons(cell: CellParts) -> dict[str, str]:
    assert cell.world is not None
    return {e["id"]: e["reason"] for e in cell.world.sim_truth()["left"]}


def test_the_job_looks_with_the_arm_and_its_shadow_out_of_the_view(tmp_path: Path) -> None:
    # the arm left over the table (jogged there, or after a push): a look from where it is
    # sees the arm across the parts and grasps astray
    base = make_scene(5, 3).parts
    where = [(230.0, 0.0, 20.0), (215.0, -30.0, 70.0), (260.0, 30.0, 120.0)]
    parts = tuple(p.moved(x, y, a) for p, (x, y, a) in zip(base, where, strict=True))
    scene = SimScene(1, parts, look=TableLook(background="mat", arm_shadow=0.35))
    cell = cell_with(tmp_path, scene, look_from=(180.0, 180.0))
    assert cell.world is not None
    cell.world.set_tool_pose(Pose(230.0, 0.0, cell.config.arm.approach_z_mm, 0.0))
    summary = run_sort_job(cell, cell.detector.detect)
    grasps = cell.world.sim_truth()["grasps"]
    assert summary["state"] == "done" and cell.world.sim_truth()["sorted"] == 3, summary
    assert grasps["tried"] == grasps["first_attempt_ok"] == 3 and grasps["astray"] == 0, grasps


def test_a_push_counts_against_the_part_it_put_there_not_where_the_jaws_stopped(
    tmp_path: Path,
) -> None:
    # two parts side by side: each blocks the other's grasp
    a = SimPart("p000", 0, 230.0, 0.0, 0.0, 11.0, 2.4, 2.4, 7)
    b = SimPart("p001", 0, 230.0, 3.0, 0.0, 11.0, 2.4, 2.4, 7)
    cell = cell_with(tmp_path, SimScene(3, (a, b)))
    rooms = look_at(cell, {"p000": 0.9, "p001": 0.9})
    assert {r.reason for r in rooms.values()} == {"blocked"}
    assert set(sim_reasons(cell).values()) == {"blocked"}
    look = table_look(cell, {"p000": 0.9, "p001": 0.9})
    singulator = Singulator(cell.job_settings(), None, None, None, None)  # type: ignore[arg-type]
    # an earlier push of a neighbour: its jaws stopped beside the pair, its part went far away
    elsewhere = {
        "end_mm": [232.0, -6.0],
        "part_at_mm": [232.0, -30.0],
        "part_from_mm": [232.0, -20.0],
    }
    singulator.tried = [dict(elsewhere), dict(elsewhere)]
    assert singulator.plan(look) is not None
    # one of the pair pushed from where it lies twice (it did not move), the other pushed to
    # where it lies twice: a person's turn
    stuck = {"end_mm": [0.0, 0.0], "part_at_mm": [230.0, -10.0], "part_from_mm": [230.0, 0.0]}
    put = {"end_mm": [0.0, 0.0], "part_at_mm": [230.0, 3.0], "part_from_mm": [230.0, 13.0]}
    singulator.tried = [dict(stuck), dict(stuck), dict(put)]
    assert singulator.plan(look) is not None  # the other is pushed once only
    singulator.tried.append(dict(put))
    assert singulator.plan(look) is None


def test_a_miss_never_leaves_two_overlapping_parts_each_under_the_other(tmp_path: Path) -> None:
    # the job takes p001 to lie under p000 (the detector is surer of p000); a grasp at p000
    # then misses: p000 may be the lower one, but not while p001 is taken to lie under it
    upper = SimPart("p000", 0, 230.0, 0.0, 0.0, 11.0, 2.4, 2.4, 7)
    lower = SimPart("p001", 0, 233.0, 0.8, 12.0, 11.0, 2.4, 2.4, 7)
    cell = cell_with(tmp_path, SimScene(4, (upper, lower), on=(("p000", "p001"),)))
    look = table_look(cell, {"p000": 0.9, "p001": 0.7})
    first, second = sorted(look.parts, key=lambda p: p.task.pick[0])
    assert first.free and second.reason == "covered" and second.by == first.task.id
    job = SortJob(cell.job_settings(), None, None, None, DirectArm(cell.arm))  # type: ignore[arg-type]
    job._misses = [first.task.pick[:2]]
    after = {p.task.id: p for p in job._with_misses(look).parts}
    assert after[second.task.id].reason == "covered"
    assert after[first.task.id].reason == "blocked" and after[first.task.id].by == second.task.id
