"""Scene files: a hostile table saved and loaded back as it was; bad files refused with the
file and the key named."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from sorter_gui.sim.__main__ import main
from sorter_gui.sim.hostile import make_hostile_scene
from sorter_gui.sim.scene_file import (
    SceneFileError,
    read_scene_file,
    scene_to_dict,
    write_scene_file,
)


def test_a_hostile_table_round_trips(tmp_path: Path) -> None:
    scene = make_hostile_scene(2, 16)
    path = tmp_path / "table.json"
    write_scene_file(path, scene)
    again = read_scene_file(path)
    assert again == scene
    assert again.on and again.look is not None and any(p.kind for p in again.parts)


def test_the_cli_saves_a_scene_and_draws_it_again(tmp_path: Path) -> None:
    scene, first, second = tmp_path / "t.json", tmp_path / "a.png", tmp_path / "b.png"
    size = ["--width", "320", "--height", "256"]
    args = ["table", "--table", "hostile", "--seed", "4", "--parts", "10", *size]
    assert main([*args, "--save-scene", str(scene), "--out", str(first)]) == 0
    assert main(["table", "--scene", str(scene), *size, "--out", str(second)]) == 0
    assert first.read_bytes() == second.read_bytes()
    assert read_scene_file(scene) == make_hostile_scene(4, 10)


def _bad(tmp_path: Path, change) -> Path:
    data = scene_to_dict(make_hostile_scene(1, 6))
    change(data)
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(data))
    return path


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda d: d.update(format="other"), "not a simulated scene"),
        (lambda d: d.update(version=9), "version 9"),
        (lambda d: d.pop("parts"), "key 'parts' is missing"),
        (lambda d: d["parts"][2].update(x_mm="left"), "parts[2]"),
        (lambda d: d["parts"][0].update(kind="banana"), "parts[0]"),
        (lambda d: d.update(on=[["p000", "nobody"]]), "on[0]"),
        (lambda d: d["look"].update(background="lava"), "look.background"),
        (lambda d: d["look"].update(glare=1), "look.glare"),
        (lambda d: d.update(names=["unobtainium"]), "names"),
    ],
)
def test_bad_scene_files_name_the_file_and_the_key(tmp_path: Path, change, message) -> None:
    path = _bad(tmp_path, change)
    with pytest.raises(SceneFileError) as caught:
        read_scene_file(path)
    text = str(caught.value)
    assert str(path) in text and message in text and "\n" not in text


def test_missing_and_broken_files(tmp_path: Path, capsys) -> None:
    with pytest.raises(SceneFileError, match="not found"):
        read_scene_file(tmp_path / "none.json")
    broken = tmp_path / "broken.json"
    broken.write_text("{")
    with pytest.raises(SceneFileError, match="not JSON"):
        read_scene_file(broken)
    assert main(["table", "--scene", str(broken), "--out", str(tmp_path / "x.png")]) == 2
    err = capsys.readouterr().err.strip()
    assert str(broken) in err and len(err.splitlines()) == 1
