"""The cached fixed test set, and the oriented overlays."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from sorter_gui.sim.synth_dataset import sample_seed
from sorter_gui.vision.detection import Detection
from sorter_gui.vision.draw import category_color, direction_segment, draw_detections


def test_make_test_set_caches_and_regenerates(tmp_path: Path) -> None:
    from sorter_gui.sim.testset import make_test_set

    first = make_test_set(tmp_path / "t", images=2, seed=3, width=160, height=128, workers=1)
    stamp = (tmp_path / "t" / "annotations.json").stat().st_mtime_ns
    again = make_test_set(tmp_path / "t", images=2, seed=3, width=160, height=128, workers=1)
    assert (tmp_path / "t" / "annotations.json").stat().st_mtime_ns == stamp  # reused
    assert again.to_dict() == first.to_dict()
    (tmp_path / "t" / "unrelated.txt").write_text("keep me")
    other = make_test_set(tmp_path / "t", images=1, seed=4, width=160, height=128, workers=1)
    assert len(other) == 1 and other.info["seed"] == 4
    assert sorted(p.name for p in (tmp_path / "t").glob("synth_*")) == ["synth_00000.png"]
    assert (tmp_path / "t" / "unrelated.txt").exists()


def test_sample_seeds_are_fixed_and_distinct() -> None:
    seeds = [sample_seed(20240613, i) for i in range(200)]
    assert len(set(seeds)) == 200
    assert seeds == [sample_seed(20240613, i) for i in range(200)]
    assert sample_seed(1, 0) != sample_seed(0, 1)


@pytest.mark.parametrize("angle", [0.0, 45.0, 90.0, 135.0, 20.0])
def test_direction_segment_runs_along_the_angle_inside_the_box(angle: float) -> None:
    box = (10.0, 20.0, 110.0, 80.0)
    (x0, y0), (x1, y1) = direction_segment(box, angle)
    measured = math.degrees(math.atan2(-(y1 - y0), x1 - x0)) % 180
    assert min(abs(measured - angle), 180 - abs(measured - angle)) < 1e-6
    for x, y in ((x0, y0), (x1, y1)):
        assert 10 <= x <= 110 and 20 <= y <= 80
    assert (x0 + x1) / 2 == pytest.approx(60) and (y0 + y1) / 2 == pytest.approx(50)


def test_draw_detections_paints_a_copy_in_the_category_colour() -> None:
    image = np.zeros((200, 300, 3), np.uint8)
    d = Detection((50, 50, 250, 150), 2, 0, 0.87, angle_deg=0.0)
    out = draw_detections(image, [d])
    assert not image.any()  # the input is untouched
    # the horizontal direction bar through the centre has the inductance colour
    assert tuple(int(v) for v in out[100, 150]) == category_color(2)
    # nothing is drawn along the vertical through the centre, off the bar and the box edges
    assert not out[80:95, 150].any()
    vertical = draw_detections(image, [Detection((50, 50, 250, 150), 2, 2, 0.5)])
    assert vertical[80:95, 150].any()
