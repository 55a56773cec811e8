"""A job on a table with a heap, a part boxed in by strangers and a free part: the three
sortable parts sorted, never a grasp at a covered part, no stranger picked, and the part it
cannot reach left to a person with a reason the simulation's own truth agrees with."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
from support import run_sort_job

from sorter_gui.cell.backends import CellParts, build_cell
from sorter_gui.config import save_toml
from sorter_gui.domain.states import JobState
from sorter_gui.sim.cell_config import sim_config
from sorter_gui.sim.looks import LOOK_NAMES
from sorter_gui.sim.scene import SimPart, SimScene
from sorter_gui.sim.scene_file import write_scene_file
from sorter_gui.vision.detection import Detection

# the job's reason for a part left -> the simulation's reasons that agree with it
AGREES = {
    "covered": {"covered"},
    "blocked": {"blocked"},
    "stranger in the way": {"blocked", "covered"},
    "out of reach": {"out of reach"},
    "unseen": {"unpicked", "out of view", "stranger"},  # something no detection saw
    "missed": {"unpicked", "blocked"},
}


def part(pid: str, x: float, y: float, angle: float, category: int = 0) -> SimPart:
    return SimPart(pid, category, x, y, angle, 11.0, 2.4, 2.4, 7)


def nut(pid: str, x: float, y: float) -> SimPart:
    return SimPart(pid, -1, x, y, 0.0, 7.0, 7.0, 3.0, 5, "nut")


def table() -> SimScene:
    boxed = part("p003", 250.0, 40.0, 0.0)
    nuts = [nut("s000", 250.0, 46.6), nut("s001", 250.0, 33.4)]
    nuts += [nut("s002", 260.5, 40.0), nut("s003", 239.5, 40.0)]
    lower = part("p001", 200.0, -30.0, 0.0, 2)
    upper = part("p002", 203.5, -30.0, 90.0, 1)  # lies across the lower one's end
    free = part("p000", 180.0, 40.0, 30.0)
    return SimScene(3, (free, lower, upper, boxed, *nuts), on=(("p002", "p001"),))


def truth_detector(cell: CellParts):
    """The simulated camera's ground truth as detections (the catalogue's parts only); a part
    another lies on scores lower, as a partly hidden part does with a real detector."""
    names = cell.detector.part_names
    world = cell.world
    assert world is not None

    def detect(image: np.ndarray) -> list[Detection]:
        out = []
        for lab in cell.camera.annotations():
            x, y, w, h = lab.bbox_xywh
            category = names.index(LOOK_NAMES[lab.category])
            cx, cy = cell.mapping.pixel_to_table([(x + w / 2, y + h / 2)])[0]
            seen = min(world.parts, key=lambda p: math.hypot(p.x_mm - cx, p.y_mm - cy))
            score = 0.7 if world.covered_by(seen.id) else 0.9
            box = (x, y, x + w, y + h)
            out.append(Detection(box, category, lab.direction, score, lab.angle_deg))
        return out

    return detect


def test_the_job_copes_and_leaves_what_it_cannot_do_with_the_sims_reasons(tmp_path: Path) -> None:
    config = sim_config(tmp_path / "jobs.sqlite", time_scale=0.01)
    config = config.model_copy(update={"sim": config.sim.model_copy(update={"fingers": True})})
    cell = build_cell(config)
    assert cell.world is not None and cell.world.jaws is not None
    cell.world.load_scene(table())
    summary = run_sort_job(cell, truth_detector(cell))
    truth = cell.world.sim_truth()
    assert summary["state"] == JobState.NEEDS_OPERATOR, summary
    assert truth["sorted"] == 3 and truth["wrong_bin"] == 0 and truth["strangers_binned"] == 0
    assert truth["grasps"]["on_covered"] == 0 and truth["grasps"]["strangers_picked"] == 0
    sim_left = {e["id"]: e["reason"] for e in truth["left"] if e["reason"] != "stranger"}
    assert list(sim_left) == ["p003"]
    unseen = [e for e in summary["left"] if e["reason"] == "unseen"]
    left = [e for e in summary["left"] if e["reason"] != "unseen"]
    nuts = [p for p in cell.world.parts if p.kind == "nut"]
    assert unseen  # the nuts: no detection saw them, the foreground did
    for entry in unseen:  # each where a nut is
        near = min(math.hypot(n.x_mm - entry["x_mm"], n.y_mm - entry["y_mm"]) for n in nuts)
        assert near < 8.0, (entry, nuts)
    where = cell.world.part("p003")  # the job's pushes may have moved it
    assert len(left) == 1 and abs(left[0]["x_mm"] - where.x_mm) < 2
    assert abs(left[0]["y_mm"] - where.y_mm) < 2
    assert sim_left["p003"] in AGREES[left[0]["reason"]], (left, truth["left"])
    assert summary["left_frame"]["frame_id"] is not None


def test_sorter_job_json_lists_the_parts_left_and_names_the_saved_frame(tmp_path: Path) -> None:
    scene = tmp_path / "table.json"
    write_scene_file(scene, table())
    config = sim_config(tmp_path / "jobs.sqlite", time_scale=0.01)
    config = config.model_copy(update={"sim": config.sim.model_copy(update={"fingers": True})})
    save_toml(tmp_path / "cell.toml", config)
    cli = [sys.executable, "-m", "sorter_gui.cell.job_cli", "--config", str(tmp_path / "cell.toml")]
    proc = subprocess.run(
        [*cli, "--sim", "--scene", str(scene), "--json"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    summary = json.loads(proc.stdout.strip().splitlines()[-1])
    assert proc.returncode == 1 and summary["state"] == "needs operator", proc.stderr
    assert summary["left"] and all(e["reason"] in AGREES for e in summary["left"])
    saved = Path(summary["left_frame"]["file"])
    assert saved.parent == tmp_path / "needs-operator" and saved.read_bytes()[:2] == b"\xff\xd8"
    sim_left = {e["reason"] for e in summary["sim_truth"]["left"]} - {"stranger"}
    assert sim_left and all(r in set().union(*AGREES.values()) for r in sim_left)
