"""The sim table's printed fiducials never reach the live view or Teach's pre-labels as parts:
the detector service paints them over and drops a detection on one."""

from __future__ import annotations

import math

import pytest

from sorter_gui.cell.backends import build_cell, fiducial_mask
from sorter_gui.cell.detector_service import detect_off_marks
from sorter_gui.sim.cell_config import sim_config


@pytest.mark.parametrize("table", ["hostile", "apart"])
def test_the_fiducials_are_kept_out_of_detection(tmp_path, table):
    parts = build_cell(sim_config(tmp_path / "jobs.sqlite", parts=4, seed=0, table=table))
    mask = fiducial_mask(parts)
    assert mask is not None and len(mask.fiducials_mm) >= 4
    parts.camera.open()
    try:
        image = parts.camera.grab().image
    finally:
        parts.camera.close()

    def on_a_mark(detections):
        centres = parts.mapping.pixel_to_table([d.center for d in detections])
        return [c for c in centres if min(math.dist(tuple(c), m) for m in mask.fiducials_mm) < 8.0]

    raw = parts.detector.detect(image)
    assert on_a_mark(raw)  # the classical detector takes the printed marks for parts
    kept = detect_off_marks(parts.detector, image, mask)
    assert not on_a_mark(kept)
    if table == "apart":  # the hostile table's strangers are seen too (the job's obstacles)
        assert len(kept) == 4  # every part on the table, and nothing else
