from __future__ import annotations

import numpy as np
import pytest

from sorter_gui.calibration.mapping import PlanarMapping
from sorter_gui.cell.tasks import remaining_near, tasks_from_detections
from sorter_gui.domain.catalogue import PAPER_PARTS
from sorter_gui.vision.detection import Detection

BINS = {
    "stabilivolt": (150.0, 150.0, -20.0),
    "drcode": (200.0, 150.0, -20.0),
    "inductance": (250.0, 150.0, -20.0),
}


def test_pixels_become_millimetres_and_angles_through_the_mapping():
    # 0.5 mm per pixel, image u along table -y, image v along table -x, origin at (300, 100)
    h = np.array([[0.0, -0.5, 300.0], [-0.5, 0.0, 100.0], [0.0, 0.0, 1.0]])
    mapping = PlanarMapping(h, gripper_offset_deg=10.0)
    det = Detection((90.0, 190.0, 110.0, 210.0), category=1, direction=2, score=0.9)
    (task,) = tasks_from_detections([det], mapping, BINS, grip_z_mm=-50.0, names=PAPER_PARTS)
    assert task.pick == pytest.approx((300.0 - 100.0, 100.0 - 50.0, -50.0))
    assert task.r == pytest.approx(mapping.gripper_angle(100.0, 200.0, 90.0))
    assert task.drop == BINS["drcode"] and task.part == task.category_name == "drcode"
    assert task.pick_pose.r == task.r
    assert task.to_reject_bin((10, 20, 30)).drop == (10.0, 20.0, 30.0)


def test_missing_bin_is_named():
    mapping = PlanarMapping(np.eye(3))
    det = Detection((0, 0, 10, 10), category=2, direction=0, score=1.0)
    with pytest.raises(KeyError, match="inductance"):
        tasks_from_detections([det], mapping, {"drcode": (0, 0, 0)}, -50.0, names=PAPER_PARTS)
    with pytest.raises(KeyError, match="outside the detector's parts"):
        tasks_from_detections([det], mapping, BINS, -50.0, names=("drcode",))


def test_parts_are_named_by_the_detectors_own_names():
    mapping = PlanarMapping(np.eye(3))
    names = ("led", "resistor")
    bins = {"resistor": (1.0, 2.0, 3.0), "led": (4.0, 5.0, 6.0)}
    det = Detection((0, 0, 10, 10), category=1, direction=0, score=1.0)
    (task,) = tasks_from_detections([det], mapping, bins, -50.0, names=names)
    assert task.part == "resistor" and task.drop == (1.0, 2.0, 3.0)


def test_remaining_near():
    mapping = PlanarMapping(np.eye(3))
    dets = [Detection((0, 0, 2, 2), 0, 0, 1.0), Detection((100, 100, 102, 102), 0, 0, 1.0)]
    picked = tasks_from_detections(dets, mapping, BINS, -50.0, names=PAPER_PARTS)
    left = tasks_from_detections(
        [Detection((5, 0, 7, 2), 0, 0, 1.0)], mapping, BINS, -50.0, names=PAPER_PARTS
    )
    assert remaining_near(picked, left, radius_mm=10.0) == {picked[0].id}
