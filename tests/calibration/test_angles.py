from __future__ import annotations

import math

import numpy as np
import pytest
from calibration_truth import camera_homography, grid_pixels, truth

from sorter_gui.calibration.angles import (
    direction_image_angle,
    gripper_rotation,
    part_table_angle,
    pick_pose,
)
from sorter_gui.calibration.fit import fit_planar
from sorter_gui.calibration.mapping import apply_homography
from sorter_gui.domain.angles import axial_difference, grasp_angle_error
from sorter_gui.domain.arm import ArmLimits, Pose
from sorter_gui.vision.detection import Detection
from sorter_gui.vision.letterbox import Letterbox

MOUNTINGS = [(0, 0), (33, 0), (-145, 0), (20, 15), (75, 28), (-60, -20)]


def seen(
    h_table_to_px: np.ndarray, x: float, y: float, theta_deg: float
) -> tuple[float, float, float]:
    """Pixel and image angle (CCW on screen) of a part axis at table (x, y) along theta."""
    t = math.radians(theta_deg)
    d = 10.0 * np.array([math.cos(t), math.sin(t)])
    centre, a, b = apply_homography(
        h_table_to_px, [[x, y], [x - d[0], y - d[1]], [x + d[0], y + d[1]]]
    )
    angle = math.degrees(math.atan2(-(b[1] - a[1]), b[0] - a[0]))
    return float(centre[0]), float(centre[1]), angle


@pytest.mark.parametrize(("yaw", "tilt"), MOUNTINGS)
def test_table_angle_is_exact_for_rotated_and_tilted_cameras(yaw: float, tilt: float) -> None:
    h = camera_homography(yaw_deg=yaw, tilt_deg=tilt)
    true = truth(yaw_deg=yaw, tilt_deg=tilt)
    px = grid_pixels(3, 3)
    fitted = fit_planar(px, true.pixel_to_table(px)).mapping
    centre = true.pixel_to_table([[640, 512]])[0]
    for dx, dy in [(0, 0), (-40, 30), (35, -45)]:
        for theta in (0.0, 17.0, 45.0, 90.0, 123.4, 179.0):
            u, v, image_angle = seen(h, centre[0] + dx, centre[1] + dy, theta)
            assert axial_difference(part_table_angle(true, u, v, image_angle), theta) < 1e-7
            assert axial_difference(part_table_angle(fitted, u, v, image_angle), theta) < 1e-4


@pytest.mark.parametrize("offset", [0.0, 90.0, -30.0])
@pytest.mark.parametrize(("yaw", "tilt"), [(33, 0), (75, 28)])
def test_gripper_angle_puts_the_jaws_across_the_part_within_the_limits(
    yaw: float, tilt: float, offset: float
) -> None:
    h = camera_homography(yaw_deg=yaw, tilt_deg=tilt)
    mapping = truth(yaw_deg=yaw, tilt_deg=tilt)
    limits = ArmLimits()
    x0, y0 = mapping.pixel_to_table([[640, 512]])[0]
    for theta in np.linspace(0, 179, 37):
        u, v, image_angle = seen(h, x0, y0, float(theta))
        r = gripper_rotation(mapping, u, v, image_angle, limits, mount_offset_deg=offset)
        assert grasp_angle_error(r, float(theta), offset) < 1e-6
        assert limits.min_j4_deg <= limits.j4_of(Pose(x0, y0, -40, r)) <= limits.max_j4_deg


def test_gripper_rotation_uses_the_mapping_offset_and_180_degree_symmetry() -> None:
    mapping = truth(yaw_deg=10)
    mapping = type(mapping)(mapping.pixel_to_table_h, gripper_offset_deg=100.0)
    u, v = 640.0, 512.0
    free = gripper_rotation(mapping, u, v, 30.0)
    limited = gripper_rotation(mapping, u, v, 30.0, ArmLimits(min_j4_deg=-60, max_j4_deg=60))
    assert axial_difference(free, limited) < 1e-9  # same jaw axis...
    x, y = mapping.pixel_to_table([[u, v]])[0]
    j4 = ArmLimits().j4_of(Pose(x, y, 0, limited))
    assert -60 <= j4 <= 60  # ...turned into the narrower range
    assert mapping.gripper_angle(u, v, 30.0) == pytest.approx(free)


def test_direction_classes_map_to_their_nominal_angles() -> None:
    assert [direction_image_angle(d) for d in range(4)] == [0.0, 45.0, 90.0, 135.0]
    for bad in (-1, 4, 1.5):
        with pytest.raises(ValueError, match="direction must be"):
            direction_image_angle(bad)


def test_pick_pose_of_a_detection_uses_its_centre_and_direction() -> None:
    yaw, tilt = 25.0, 10.0
    h = camera_homography(yaw_deg=yaw, tilt_deg=tilt)
    mapping = truth(yaw_deg=yaw, tilt_deg=tilt)
    x0, y0 = mapping.pixel_to_table([[700, 480]])[0]
    u, v, image_angle = seen(h, x0, y0, 60.0)
    det = Detection((u - 20, v - 10, u + 20, v + 10), 0, 1, 0.9, angle_deg=image_angle)
    pose = pick_pose(mapping, det, -50.0, ArmLimits())
    assert (pose.x, pose.y, pose.z) == pytest.approx((x0, y0, -50.0))
    assert grasp_angle_error(pose.r, 60.0) < 1e-6
    coarse = pick_pose(mapping, Detection(det.box_xyxy, 0, 1, 0.9), -50.0)
    assert axial_difference(coarse.r, part_table_angle(mapping, u, v, 45.0)) < 1e-9


def test_non_finite_input_is_refused() -> None:
    with pytest.raises(ValueError, match="finite"):
        part_table_angle(truth(), float("nan"), 0.0, 0.0)


def test_jacobian_matches_the_homography_derivative() -> None:
    mapping = truth(yaw_deg=40, tilt_deg=20)
    h = mapping.pixel_to_table_h
    for u, v in [(0.0, 0.0), (640.0, 512.0), (1200.0, 90.0)]:
        p = np.array([u, v, 1.0])
        w = h[2] @ p
        xy = h[:2] @ p / w
        exact = (h[:2, :2] - np.outer(xy, h[2, :2])) / w
        assert np.allclose(mapping.jacobian(u, v), exact, rtol=1e-7, atol=1e-12)


@pytest.mark.parametrize("aspect", ["4:3", "16:9"])
@pytest.mark.parametrize("theta", [0.0, 22.5, 37.0, 90.0, 144.0])
def test_a_table_angle_round_trips_through_letterbox_and_calibration(
    aspect: str, theta: float
) -> None:
    """Table angle → pixels of a tilted, rotated camera → letterbox → network angle → frame
    → calibration → the same table angle."""
    w, h = {"4:3": (1024, 768), "16:9": (1280, 720)}[aspect]
    h_table_to_px = camera_homography(yaw_deg=33.0, tilt_deg=12.0)
    mapping = truth(yaw_deg=33.0, tilt_deg=12.0)
    x, y = mapping.pixel_to_table([[w / 2, h / 2]])[0]
    t = math.radians(theta)
    ends = apply_homography(
        h_table_to_px,
        [[x - 8 * math.cos(t), y - 8 * math.sin(t)], [x + 8 * math.cos(t), y + 8 * math.sin(t)]],
    )
    box = Letterbox(w, h, 480, 384)
    a, b = box.boxes_to_input(np.concatenate([ends[0], ends[1]])[None])[0].reshape(2, 2)
    network_angle = math.degrees(math.atan2(-(b[1] - a[1]), b[0] - a[0])) % 180.0
    u, v = box.boxes_to_frame(np.concatenate([(a + b) / 2, (a + b) / 2])[None])[0][:2]
    assert axial_difference(part_table_angle(mapping, u, v, network_angle), theta) < 1e-6
