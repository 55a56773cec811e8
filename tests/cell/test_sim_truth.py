"""``sorter-job --sim --scene FILE --json``: a saved table sorted, and the sim's own truth in the
summary (``sim_truth``), so a job can be scored from outside."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from sorter_gui.cell.backends import build_cell
from sorter_gui.config import ConfigError, SimConfig, load_app_config, save_toml
from sorter_gui.sim.cell_config import sim_config
from sorter_gui.sim.hostile import make_hostile_scene
from sorter_gui.sim.scene import SimPart, SimScene, make_scene
from sorter_gui.sim.scene_file import write_scene_file

CLI = [sys.executable, "-m", "sorter_gui.cell.job_cli"]


def run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([*CLI, *args], capture_output=True, text=True, timeout=180)


def test_a_saved_scene_is_sorted_and_the_truth_is_in_the_summary(tmp_path: Path) -> None:
    parts = make_scene(21, 4).parts
    scene = tmp_path / "table.json"
    write_scene_file(scene, SimScene(21, parts))
    config = tmp_path / "cell.toml"
    save_toml(config, sim_config(tmp_path / "jobs.sqlite", parts=9, time_scale=0.02))
    proc = run("--config", str(config), "--sim", "--scene", str(scene), "--json", "--no-records")
    summary = json.loads(proc.stdout.strip().splitlines()[-1])
    truth = summary["sim_truth"]
    assert proc.returncode == 0, proc.stderr
    # the scene's four parts, not sim.parts = 9
    assert truth["catalogue_parts"] == 4
    assert truth["sorted"] == 4 and truth["wrong_bin"] == 0 and truth["strangers_binned"] == 0
    assert truth["left"] == []
    expected: dict[str, dict[str, int]] = {}
    for p in parts:
        counts = expected.setdefault(p.category_name, {})
        counts[p.category_name] = counts.get(p.category_name, 0) + 1
    assert {b: c for b, c in truth["bins"].items() if c} == expected
    assert truth["grasps"]["first_attempt_ok"] == truth["grasps"]["parts_tried"] == 4


def test_a_stranger_left_on_the_table_is_listed_with_its_reason(tmp_path: Path) -> None:
    parts = make_scene(5, 2).parts
    coin = SimPart("s000", -1, 0.0, 0.0, 0.0, 22.0, 22.0, 1.7, 3, "coin")
    out_of_view = coin.moved(150.0, -120.0)  # in reach, beside the camera's view
    scene = tmp_path / "table.json"
    write_scene_file(scene, SimScene(5, (*parts, out_of_view)))
    config = tmp_path / "cell.toml"
    save_toml(config, sim_config(tmp_path / "jobs.sqlite", time_scale=0.02))
    proc = run("--config", str(config), "--sim", "--scene", str(scene), "--json", "--no-records")
    summary = json.loads(proc.stdout.strip().splitlines()[-1])
    truth = summary["sim_truth"]
    assert proc.returncode == 0, proc.stderr  # strangers stay: only catalogue parts count
    assert truth["catalogue_parts"] == 2 and truth["sorted"] == 2
    assert truth["left"] == [{"id": "s000", "part": "coin", "reason": "stranger"}]


def test_a_bad_scene_file_is_one_line_naming_it(tmp_path: Path) -> None:
    bad = tmp_path / "bad.json"
    bad.write_text('{"format": "sorter_gui.simscene", "version": 1, "seed": 0}')
    config = tmp_path / "cell.toml"
    save_toml(config, sim_config(tmp_path / "jobs.sqlite", time_scale=0.02))
    proc = run("--config", str(config), "--sim", "--scene", str(bad), "--no-records")
    err = proc.stderr.strip().splitlines()[-1]
    assert proc.returncode == 2 and str(bad) in err and "'names'" in err
    proc = run("--config", str(config), "--scene", str(bad), "--no-records")
    assert proc.returncode == 2 and "--scene needs --sim" in proc.stderr


def test_sim_scene_in_a_config_is_found_beside_it_and_a_bad_one_is_named(tmp_path: Path) -> None:
    scene = make_hostile_scene(8, 6)
    write_scene_file(tmp_path / "table.json", scene)
    path = tmp_path / "cell.toml"
    cfg = sim_config(tmp_path / "jobs.sqlite")
    save_toml(path, cfg.model_copy(update={"sim": SimConfig(scene=Path("table.json"))}))
    config = load_app_config(path)
    assert config.sim.scene == tmp_path / "table.json"
    world = build_cell(config).world
    assert {p.id for p in world.parts} == {p.id for p in scene.parts}
    assert world.lies_on() == dict(scene.on) and world.look == scene.look
    (tmp_path / "table.json").write_text("[]")
    with pytest.raises(ConfigError, match=r"sim\.scene: .*table\.json: not a simulated scene"):
        build_cell(load_app_config(path))
