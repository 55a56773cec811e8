"""Angles survive the way to the network and back: letterbox at 4:3, 5:4 and 16:9 (the
calibration half of the round trip is in tests/calibration/test_angles.py)."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from sorter_gui.domain.angles import axial_difference
from sorter_gui.vision.letterbox import Letterbox, letterbox_for

FRAMES = {"4:3": (1024, 768), "5:4": (1280, 1024), "16:9": (1280, 720), "tall": (720, 1280)}
INPUT = (480, 384)


def bar_frame(width: int, height: int, centre: tuple[float, float], angle_deg: float):
    """A dark frame with one bright 120 x 14 px bar along ``angle_deg`` (CCW on screen)."""
    frame = np.zeros((height, width, 3), np.uint8)
    rect = (centre, (120.0, 14.0), -angle_deg)  # OpenCV's angle is clockwise on screen
    corners = cv2.boxPoints(rect)
    cv2.fillConvexPoly(frame, np.round(corners * 16).astype(np.int32), (255, 255, 255), 16, 4)
    return frame, corners


def measured_angle(image: np.ndarray) -> float:
    """The bar's long-axis angle (CCW on screen, [0, 180)) from its pixels."""
    ys, xs = np.nonzero(image[:, :, 0] > 127)
    pts = np.stack([xs, -ys], axis=1).astype(np.float64)
    pts -= pts.mean(0)
    _, vecs = np.linalg.eigh(pts.T @ pts)
    major = vecs[:, -1]
    return math.degrees(math.atan2(major[1], major[0])) % 180.0


@pytest.mark.parametrize("aspect", FRAMES)
@pytest.mark.parametrize("angle", [0.0, 30.0, 45.0, 101.0, 150.0])
def test_the_network_sees_the_angle_the_frame_shows(aspect: str, angle: float) -> None:
    w, h = FRAMES[aspect]
    frame, _ = bar_frame(w, h, (w * 0.4, h * 0.55), angle)
    box = letterbox_for(frame, *INPUT)
    fitted = box.apply(frame, (0, 0, 0))
    assert fitted.shape == (INPUT[1], INPUT[0], 3)
    assert axial_difference(measured_angle(fitted), angle) < 1.0
    # what the old per-axis resize did: a 16:9 frame stretched to 5:4 bends the angle
    stretched = cv2.resize(frame, INPUT, interpolation=cv2.INTER_AREA)
    if aspect == "16:9" and angle == 45.0:
        assert axial_difference(measured_angle(stretched), angle) > 8.0


@pytest.mark.parametrize("aspect", FRAMES)
def test_boxes_map_back_to_the_frame_exactly(aspect: str) -> None:
    w, h = FRAMES[aspect]
    box = Letterbox(w, h, *INPUT)
    cw, ch = box.content_size
    assert cw == INPUT[0] or ch == INPUT[1]
    assert abs(cw / ch - w / h) < 0.02
    frame_boxes = np.array([[10.0, 20.0, 200.0, 90.0], [w - 50.0, h - 40.0, w, h]])
    back = box.boxes_to_frame(box.boxes_to_input(frame_boxes))
    np.testing.assert_allclose(back, frame_boxes, atol=1e-9)
    # a box the network puts in the fill is clipped to the frame
    beyond = box.boxes_to_frame(np.array([[0.0, 0.0, INPUT[0] + 10.0, INPUT[1] + 10.0]]))
    assert beyond[0, 2] <= w and beyond[0, 3] <= h
