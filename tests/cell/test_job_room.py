"""The job's judgement of a grasp's room against the simulated table's own truth: the arm's
soft shadow is light, not a thing in the way; of two overlapping parts, the one that shows less
of its length lies underneath."""

from __future__ import annotations

import math
from pathlib import Path

from sorter_gui.cell.backends import CellParts, build_cell
from sorter_gui.cell.grasp_room import LeftReason, PartRoom
from sorter_gui.cell.job_looks import Looker
from sorter_gui.domain.arm import Pose
from sorter_gui.sim.cell_config import sim_config
from sorter_gui.sim.hostile import TableLook
from sorter_gui.sim.looks import LOOK_NAMES
from sorter_gui.sim.scene import SimPart, SimScene
from sorter_gui.vision.detection import Detection


def cell_with(tmp_path: Path, scene: SimScene) -> CellParts:
    config = sim_config(tmp_path / "jobs.sqlite")
    config = config.model_copy(update={"sim": config.sim.model_copy(update={"fingers": True})})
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


def look_at(cell: CellParts, scores: dict[str, float]) -> dict[str, PartRoom]:
    """{sim part id: the job's room for it} from one frame."""
    settings = cell.job_settings()
    looker = Looker(
        settings.mapping, settings.bins, settings.grip_z_mm, settings.part_names, settings.room
    )
    cell.camera.open()
    try:
        image = cell.camera.grab().image
    finally:
        cell.camera.close()
    look = looker.look(truth_detections(cell, scores), image, "p")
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


def run_job(cell: CellParts) -> dict:
    from sorter_gui.cell.job import SortJob
    from sorter_gui.cell.job_cli import DirectArm, direct_capture
    from sorter_gui.cell.planner_service import plan_function

    cell.camera.open()
    cell.arm.connect()
    try:
        return SortJob(
            cell.job_settings(),
            capture=direct_capture(cell.camera),
            detect=cell.detector.detect,
            plan_fn=plan_function(cell.config.planner),
            arm=DirectArm(cell.arm),
        ).run()
    finally:
        cell.arm.close()
        cell.camera.close()
