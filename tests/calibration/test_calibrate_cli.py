from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from calibration_truth import grid_pixels, truth

from sorter_gui.calibration.cli import main

TRUE = truth(yaw_deg=25, tilt_deg=8)


def points_file(
    tmp_path: Path, pixels: np.ndarray, extra: dict | None = None, noise_px: float = 0.0
) -> Path:
    xy = TRUE.pixel_to_table(pixels)
    clicked = pixels + np.random.default_rng(5).normal(0, noise_px, pixels.shape)
    data = {
        "pairs": [
            {"pixel": p.tolist(), "arm": a.tolist()} for p, a in zip(clicked, xy, strict=True)
        ]
    }
    data.update(extra or {})
    path = tmp_path / "points.json"
    path.write_text(json.dumps(data))
    return path


def test_fit_check_apply(tmp_path: Path, capsys) -> None:
    camera = {"camera": {"name": "sim", "width": 1280, "height": 1024}}
    pts = points_file(tmp_path, grid_pixels(3, 3), camera, noise_px=0.5)
    cal = tmp_path / "cal.json"
    assert main(["fit", str(pts), "--out", str(cal), "--arm", "sim"]) == 0
    out = capsys.readouterr().out
    assert "fit error: RMS" in out and "max" in out and "leave-one-out" in out
    assert json.loads(cal.read_text())["camera"]["name"] == "sim"

    assert main(["check", str(cal), "--camera", "sim", "--image-size", "1280x1024"]) == 0
    assert "valid" in capsys.readouterr().out
    assert main(["check", str(cal), "--max-rms", "0.0001"]) == 1
    assert "above --max-rms" in capsys.readouterr().err
    assert main(["check", str(cal), "--image-size", "640x480"]) == 1
    assert "camera.width is 1280" in capsys.readouterr().err

    assert main(["apply", str(cal), "640", "512", "100", "-20", "--json"]) == 0
    got = np.array(json.loads(capsys.readouterr().out))
    assert got.shape == (2, 2)
    assert np.abs(got - TRUE.pixel_to_table([[640, 512], [100, -20]])).max() < 0.5
    assert main(["apply", str(cal), "640", "512"]) == 0
    assert "640 512 ->" in capsys.readouterr().out


@pytest.mark.parametrize(
    ("content", "message"),
    [
        ('{"pairs": [{"pixel": [1, 2], "arm": [3, 4]}]}', "at least 4 point pairs"),
        ('{"pairs": [{"pixel": [1, 2]}]}', "key 'pairs.0'"),
        ('{"pairs": [{"pixel": [1, "x"], "arm": [3, 4]}]}', "key 'pairs.0.pixel'"),
        ('{"points": []}', "key 'pairs'"),
        ("not json", "cannot read points file"),
    ],
)
def test_fit_refuses_bad_points_with_one_line(tmp_path: Path, capsys, content, message) -> None:
    pts = tmp_path / "points.json"
    pts.write_text(content)
    assert main(["fit", str(pts), "--out", str(tmp_path / "cal.json")]) == 1
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1
    assert not (tmp_path / "cal.json").exists()


def test_fit_refuses_collinear_points(tmp_path: Path, capsys) -> None:
    px = np.column_stack([np.linspace(100, 1100, 6), np.linspace(100, 900, 6)])
    assert main(["fit", str(points_file(tmp_path, px)), "--out", str(tmp_path / "c.json")]) == 1
    assert "on one line" in capsys.readouterr().err


def test_console_script_exits_non_zero_without_traceback(tmp_path: Path) -> None:
    (tmp_path / "bad.json").write_text('{"format": "sorter-calibration"}')
    result = subprocess.run(
        [sys.executable, "-m", "sorter_gui.calibration.cli", "check", str(tmp_path / "bad.json")],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert result.returncode == 1
    assert "bad.json: key 'version'" in result.stderr
    assert "Traceback" not in result.stderr
    result = subprocess.run(
        [sys.executable, "-m", "sorter_gui.calibration.cli", "apply", "missing.json", "1", "2"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert result.returncode == 1 and "not found" in result.stderr


def test_lens_from_checkerboard_images_then_fit_with_it(tmp_path: Path, capsys) -> None:
    import cv2
    from calibration_truth import BOARD_POSES, PATTERN, SQUARE_MM, ideal_of_observed, render_board

    ideal = ideal_of_observed()
    images = []
    for i, (rvec, tvec) in enumerate(BOARD_POSES):
        path = tmp_path / f"board{i}.png"
        cv2.imwrite(str(path), render_board(ideal, rvec, tvec))
        images.append(str(path))
    lens = tmp_path / "lens.json"
    pattern = f"{PATTERN[0]}x{PATTERN[1]}"
    args = [
        "lens",
        *images,
        "--pattern",
        pattern,
        "--square-mm",
        str(SQUARE_MM),
        "--out",
        str(lens),
    ]
    assert main(args) == 0
    assert "reprojection RMS" in capsys.readouterr().out
    assert json.loads(lens.read_text())["image_size"] == [640, 480]
    px = grid_pixels(3, 3) / 2  # the lens is for 640x480 images
    pts = points_file(tmp_path, px)
    assert main(["fit", str(pts), "--out", str(tmp_path / "cal.json"), "--lens", str(lens)]) == 0
    doc = json.loads((tmp_path / "cal.json").read_text())
    assert doc["model"]["lens"]["image_size"] == [640, 480]
    with pytest.raises(SystemExit) as exit_info:  # argparse: usage line and exit status 2
        main(["lens", images[0], "--pattern", "bad", "--square-mm", "5", "--out", "x"])
    assert exit_info.value.code == 2
    assert "expected COLSxROWS" in capsys.readouterr().err
