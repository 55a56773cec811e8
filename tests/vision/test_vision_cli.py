"""sorter-dataset, sorter-eval and sorter-detect: happy paths and one-line error exits."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
from vision_helpers import make_dataset

from sorter_gui.vision import dataset_cli, detect_cli, eval_cli
from sorter_gui.vision.dataset import ANNOTATIONS_FILE, CocoDataset


def one_line_error(capsys: pytest.CaptureFixture[str], prog: str) -> str:
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"{prog}: error: ")
    assert "\n" not in err and "Traceback" not in err
    return err


@pytest.fixture(scope="module")
def synth_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("synth") / "data"
    code = dataset_cli.main(
        [
            "synth",
            "--images",
            "3",
            "--seed",
            "5",
            "--out",
            str(out),
            "--width",
            "320",
            "--height",
            "256",
            "--workers",
            "1",
        ]
    )
    assert code == 0
    return out


def test_synth_check_show(synth_dir: Path, tmp_path: Path, capsys) -> None:
    dataset = CocoDataset.load(synth_dir)
    assert len(dataset) == 3 and dataset.annotations
    assert dataset.info["seed"] == 5
    assert cv2.imread(str(dataset.image_path(dataset.images[0]))).shape == (256, 320, 3)
    capsys.readouterr()
    assert dataset_cli.main(["check", str(synth_dir)]) == 0
    assert "OK, 3 images" in capsys.readouterr().out
    sheet = tmp_path / "sheet.png"
    assert dataset_cli.main(["show", str(synth_dir), "--out", str(sheet), "--columns", "2"]) == 0
    image = cv2.imread(str(sheet))
    assert image is not None and image.shape[1] == 2 * 400 + 4


def test_synth_is_deterministic(synth_dir: Path, tmp_path: Path) -> None:
    again = tmp_path / "again"
    args = [
        "synth",
        "--images",
        "3",
        "--seed",
        "5",
        "--out",
        str(again),
        "--width",
        "320",
        "--height",
        "256",
        "--workers",
        "2",
    ]
    assert dataset_cli.main(args) == 0
    a = json.loads((synth_dir / ANNOTATIONS_FILE).read_text())
    b = json.loads((again / ANNOTATIONS_FILE).read_text())
    assert a["annotations"] == b["annotations"]
    for entry in a["images"]:
        assert (synth_dir / entry["file_name"]).read_bytes() == (
            again / entry["file_name"]
        ).read_bytes()


def test_dataset_cli_errors(tmp_path: Path, capsys) -> None:
    assert dataset_cli.main(["check", str(tmp_path / "none")]) == 2
    assert "annotation file not found" in one_line_error(capsys, "sorter-dataset")
    make_dataset(tmp_path / "d", images=2)
    (tmp_path / "d" / "img_000.png").unlink()
    assert dataset_cli.main(["check", str(tmp_path / "d")]) == 1
    assert "is missing" in capsys.readouterr().err
    (tmp_path / "d" / ANNOTATIONS_FILE).write_text("{not json")
    assert dataset_cli.main(["show", str(tmp_path / "d"), "--out", str(tmp_path / "s.png")]) == 2
    assert "not valid JSON" in one_line_error(capsys, "sorter-dataset")
    make_dataset(tmp_path / "e", images=1)
    assert dataset_cli.main(["synth", "--images", "1", "--out", str(tmp_path / "e")]) == 2
    assert "already holds a dataset" in one_line_error(capsys, "sorter-dataset")
    with pytest.raises(SystemExit) as info:
        dataset_cli.main(["synth", "--images", "0", "--out", str(tmp_path / "f")])
    assert info.value.code == 2


def test_synth_hostile_table(tmp_path: Path, capsys) -> None:
    out = tmp_path / "hostile"
    argv = ["synth", "--images", "2", "--seed", "4", "--out", str(out), "--width", "320"]
    argv += ["--height", "256", "--table", "hostile", "--parts-per-image", "9", "9"]
    assert dataset_cli.main(argv) == 0
    dataset = CocoDataset.load(out)
    assert dataset.info["options"]["table"] == "hostile"
    assert [len(dataset.annotations_for(e.id)) for e in dataset.images] == [9, 9]
    bad = ["synth", "--images", "1", "--out", str(tmp_path / "b"), "--parts-per-image", "5", "2"]
    assert dataset_cli.main(bad) == 2
    assert "expected MIN <= MAX, got 5 2" in one_line_error(capsys, "sorter-dataset")


def test_detect_then_eval(synth_dir: Path, tmp_path: Path, capsys) -> None:
    pred = tmp_path / "pred.json"
    draw = tmp_path / "draw"
    assert (
        detect_cli.main(
            [str(synth_dir), "--detector", "classic", "--json", str(pred), "--draw", str(draw)]
        )
        == 0
    )
    results = json.loads(pred.read_text())
    ids = {e.id for e in CocoDataset.load(synth_dir).images}
    assert results and {r["image_id"] for r in results} <= ids
    assert {"image_id", "category_id", "bbox", "score", "direction", "angle"} <= set(results[0])
    assert len(list(draw.glob("*.png"))) == 3
    metrics = tmp_path / "m.json"
    assert (
        eval_cli.main(
            ["--data", str(synth_dir), "--predictions", str(pred), "--json", str(metrics)]
        )
        == 0
    )
    out = capsys.readouterr().out
    assert "(a) category" in out and "(c) direction accuracy" in out
    m = json.loads(metrics.read_text())
    assert set(m) == {
        "category",
        "category_direction",
        "direction_accuracy",
        "angle",
        "per_class",
        "operating_point",
    }
    # no --model or --score-threshold: the figures at the old default threshold, said so
    assert m["operating_point"]["threshold"] == 0.5 and "score threshold 0.500: the default" in out
    assert 0.0 <= m["category"]["map50"] <= 1.0 and set(m["category"]) == {"map50", "map50_95"}
    assert len(m["per_class"]) == 15


def test_detect_single_image_and_plain_folder(synth_dir: Path, tmp_path: Path, capsys) -> None:
    image = next(synth_dir.glob("*.png"))
    assert detect_cli.main([str(image)]) == 0
    assert f"{image.name} (image_id 1)" in capsys.readouterr().out
    folder = tmp_path / "plain"
    folder.mkdir()
    for p in sorted(synth_dir.glob("*.png"))[:2]:
        (folder / p.name).write_bytes(p.read_bytes())
    pred = tmp_path / "p.json"
    assert detect_cli.main([str(folder), "--json", str(pred)]) == 0
    assert {r["image_id"] for r in json.loads(pred.read_text())} <= {1, 2}


def test_detect_and_eval_errors(tmp_path: Path, capsys) -> None:
    assert detect_cli.main([str(tmp_path / "missing.png")]) == 2
    assert "no such image file or folder" in one_line_error(capsys, "sorter-detect")
    assert detect_cli.main([str(tmp_path), "--model", str(tmp_path / "m.pt")]) == 2
    one_line_error(capsys, "sorter-detect")
    image = tmp_path / "x.png"
    cv2.imwrite(str(image), np.full((64, 64, 3), 128, np.uint8))
    assert detect_cli.main([str(image), "--model", str(tmp_path / "m.pt")]) == 2
    assert "model file not found" in one_line_error(capsys, "sorter-detect")
    assert detect_cli.main([str(image), "--detector", "classic", "--model", str(image)]) == 2
    assert "not both" in one_line_error(capsys, "sorter-detect")
    (tmp_path / "broken.png").write_bytes(b"not a png")
    assert detect_cli.main([str(tmp_path / "broken.png")]) == 2
    assert "cannot be read as an image" in one_line_error(capsys, "sorter-detect")

    make_dataset(tmp_path / "d", images=1)
    bad = tmp_path / "bad.json"
    bad.write_text(
        json.dumps(
            [{"image_id": 1, "category_id": 9, "bbox": [0, 0, 1, 1], "score": 1, "direction": 0}]
        )
    )
    assert eval_cli.main(["--data", str(tmp_path / "d"), "--predictions", str(bad)]) == 2
    assert "'category_id' must be 1..3" in one_line_error(capsys, "sorter-eval")
    assert (
        eval_cli.main(["--data", str(tmp_path / "d"), "--predictions", str(tmp_path / "no")]) == 2
    )
    assert "predictions file not found" in one_line_error(capsys, "sorter-eval")


def test_console_script_exits_nonzero_without_traceback(tmp_path: Path) -> None:
    run = subprocess.run(
        [
            sys.executable,
            "-m",
            "sorter_gui.vision.eval_cli",
            "--data",
            str(tmp_path),
            "--predictions",
            str(tmp_path / "p.json"),
        ],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert run.returncode == 2
    assert run.stderr.strip().startswith("sorter-eval: error:") and "Traceback" not in run.stderr


def test_model_options_pass_through_to_load_detector(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys
) -> None:
    """--model goes through sorter_gui.vision.diffddet.load_detector (a stand-in module here, so
    the test needs no checkpoint and no torch)."""
    import types

    from sorter_gui.vision.detection import Detection, Detector

    calls = []

    class Fixed(Detector):
        name = "fake-diffddet"

        def detect(self, image: np.ndarray) -> list[Detection]:
            return [Detection((1.0, 2.0, 30.0, 12.0), 1, 3, 0.75)]

    def load_detector(path, device="cpu", steps=1, score_threshold=0.5):
        calls.append((Path(path), device, steps, score_threshold))
        return Fixed()

    fake = types.ModuleType("sorter_gui.vision.diffddet")
    fake.load_detector = load_detector  # type: ignore[attr-defined]
    monkeypatch.setitem(sys.modules, "sorter_gui.vision.diffddet", fake)
    model = tmp_path / "model.pt"
    model.write_bytes(b"weights")
    image = tmp_path / "frame.png"
    cv2.imwrite(str(image), np.full((48, 64, 3), 90, np.uint8))
    pred = tmp_path / "p.json"
    args = [
        str(image),
        "--model",
        str(model),
        "--steps",
        "4",
        "--device",
        "cuda:1",
        "--score-threshold",
        "0.3",
        "--json",
        str(pred),
    ]
    assert detect_cli.main(args) == 0
    assert calls == [(model, "cuda:1", 4, 0.3)]
    (result,) = json.loads(pred.read_text())
    assert result["category_id"] == 2 and result["direction"] == 3
    assert result["bbox"] == [1.0, 2.0, 29.0, 10.0]
    # a detector without an angle: the class angle, with no confidence in it
    assert result["angle"] == 135.0 and result["angle_confidence"] == 0.0
    assert "fake-diffddet: 1 detections in 1 images" in capsys.readouterr().out
