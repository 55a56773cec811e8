"""python -m sorter_gui.sim: writes an image, one-line errors for bad input."""

from __future__ import annotations

from pathlib import Path

import cv2
import pytest

from sorter_gui.sim.__main__ import main


def test_writes_a_table_and_a_sample(tmp_path: Path) -> None:
    size = ["--width", "640", "--height", "512"]
    table = ["table", "--seed", "1", *size, "--marker", "--tool", "220", "0"]
    assert main([*table, "--out", str(tmp_path / "t.png")]) == 0
    assert cv2.imread(str(tmp_path / "t.png")).shape == (512, 640, 3)
    assert main(["synth", "--labels", *size, "--out", str(tmp_path / "s.png")]) == 0
    assert cv2.imread(str(tmp_path / "s.png")).shape == (512, 640, 3)


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["table", "--parts", "500", "--width", "640", "--height", "512"], "fewer parts"),
        (["synth", "--width", "640", "--height", "512", "--suffix"], None),
    ],
)
def test_bad_input_exits_non_zero(tmp_path: Path, capsys, args: list[str], message) -> None:
    if message is None:
        with pytest.raises(SystemExit) as caught:
            main([*args, "--out", str(tmp_path / "x.png")])
        assert caught.value.code != 0
        return
    assert main([*args, "--out", str(tmp_path / "x.png")]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1 and not (tmp_path / "x.png").exists()


def test_unknown_image_type_is_refused(tmp_path: Path, capsys) -> None:
    assert (
        main(["synth", "--width", "640", "--height", "512", "--out", str(tmp_path / "x.foo")]) == 2
    )
    assert "cannot encode" in capsys.readouterr().err
