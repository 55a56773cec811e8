"""Calibration against the simulated cell, whose camera mapping is known exactly."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sorter_gui.calibration.angles import gripper_rotation, part_table_angle
from sorter_gui.calibration.fit import fit_planar
from sorter_gui.calibration.lens import calibrate_from_corners, checkerboard_object_points
from sorter_gui.calibration.mapping import PlanarMapping
from sorter_gui.calibration.marker import find_marker
from sorter_gui.domain.angles import axial_difference, grasp_angle_error
from sorter_gui.domain.arm import ArmLimits, GripperState, MoveMode, PickParams, Pose
from sorter_gui.sim import CameraMount, SimArm, SimCamera, SimWorld, make_scene
from sorter_gui.sim.scene_render import TOOL_MARKER_RADIUS_MM

MOUNTS = {
    "default": CameraMount(),
    "rotated": CameraMount(rotation_deg=35.0),
    "tilted": CameraMount(rotation_deg=-20.0, tilt_per_mm=(4e-4, -3e-4)),
}


def arm_grid(mapping: PlanarMapping, width: int, height: int, n: int = 3) -> np.ndarray:
    """n x n arm positions spread over the camera's view (10 % in from its edges)."""
    u = np.linspace(0.1 * width, 0.9 * width, n)
    v = np.linspace(0.1 * height, 0.9 * height, n)
    uu, vv = np.meshgrid(u, v)
    return mapping.pixel_to_table(np.column_stack([uu.ravel(), vv.ravel()]))


def whole_view_error_mm(fitted: PlanarMapping, true: PlanarMapping, w: int, h: int) -> np.ndarray:
    uu, vv = np.meshgrid(np.linspace(0, w, 41), np.linspace(0, h, 33))
    px = np.column_stack([uu.ravel(), vv.ravel()])
    return np.linalg.norm(fitted.pixel_to_table(px) - true.pixel_to_table(px), axis=1)


@pytest.mark.parametrize("mount", list(MOUNTS))
def test_nine_clicked_points_recover_the_sim_mapping_within_half_a_millimetre(mount) -> None:
    camera = SimCamera(SimWorld(mount=MOUNTS[mount]))
    true = camera.mapping()
    arm = arm_grid(true, camera.width, camera.height)
    clicked_truth = true.table_to_pixel(arm)
    rng = np.random.default_rng(7)
    for _ in range(10):
        clicks = clicked_truth + rng.normal(0, 0.5, clicked_truth.shape)
        fit = fit_planar(clicks, arm)
        err = whole_view_error_mm(fit.mapping, true, camera.width, camera.height)
        assert math.sqrt(float(np.mean(err**2))) <= 0.5
        assert not fit.outliers.any()


@pytest.mark.parametrize("mount", ["rotated", "tilted"])
def test_angle_mapping_is_exact_for_the_sim_parts(mount) -> None:
    world = SimWorld(make_scene(3, 10, mount=MOUNTS[mount]), mount=MOUNTS[mount])
    camera = SimCamera(world)
    true = camera.mapping()
    arm = arm_grid(true, camera.width, camera.height)
    fitted = fit_planar(true.table_to_pixel(arm), arm).mapping
    renderer = camera.renderer()
    for part in world.parts:
        u, v = true.table_to_pixel([part.center])[0]
        image_angle = renderer.image_angle(part)
        assert axial_difference(part_table_angle(true, u, v, image_angle), part.angle_deg) < 1e-6
        assert axial_difference(part_table_angle(fitted, u, v, image_angle), part.angle_deg) < 1e-3
        r = gripper_rotation(fitted, u, v, image_angle, ArmLimits())
        assert grasp_angle_error(r, part.angle_deg, world.gripper_offset_deg) < 1e-3


def test_lens_distortion_from_checkerboards_of_the_sim_lens() -> None:
    import cv2

    world = SimWorld(mount=CameraMount(k1=-0.12, k2=0.03))
    camera = SimCamera(world)
    geometry = camera.geometry
    true = camera.mapping()
    assert true.lens is not None
    pattern, square = (9, 6), 25.0
    obj = checkerboard_object_points(pattern, square)
    rng = np.random.default_rng(1)
    views = []
    for cx, cy in [(0, 0), (-170, -130), (170, -130), (-170, 130), (170, 130), (0, -140),
                   (0, 140), (-190, 0), (190, 0)]:  # fmt: skip
        rvec = rng.uniform(-0.2, 0.2, 3)
        tvec = np.array([cx - 100.0, cy - 62.5, 700.0])
        pts, _ = cv2.projectPoints(obj, rvec, tvec, geometry.camera_matrix, geometry.dist_coeffs)
        views.append(pts.reshape(-1, 2) + rng.normal(0, 0.1, (len(obj), 2)))
    lens = calibrate_from_corners(views, pattern, square, (camera.width, camera.height))
    arm = arm_grid(true, camera.width, camera.height, 4)
    clicks = true.table_to_pixel(arm)
    with_lens = fit_planar(clicks, arm, lens=lens)
    without = fit_planar(clicks, arm, ransac_threshold_mm=50)
    err_with = whole_view_error_mm(with_lens.mapping, true, camera.width, camera.height)
    err_without = whole_view_error_mm(without.mapping, true, camera.width, camera.height)
    assert math.sqrt(float(np.mean(err_with**2))) < 0.2
    assert err_without.max() > 3 * err_with.max()


def test_marker_is_found_within_a_pixel_wherever_the_tool_is() -> None:
    world = SimWorld(make_scene(1, 8))
    camera = SimCamera(world, fps=None)
    true = camera.mapping()
    radius = TOOL_MARKER_RADIUS_MM * camera.geometry.scale_px_per_mm
    rng = np.random.default_rng(3)
    arm = arm_grid(true, camera.width, camera.height, 3)
    world.tool_marker_visible = True
    for x, y in arm:
        world.set_tool_pose(Pose(float(x), float(y), -30.0, float(rng.uniform(-90, 90))))
        image = camera.render()
        expected = true.table_to_pixel([[x, y]])[0]
        for hint in (radius, None):
            hit = find_marker(image, hint)
            assert hit is not None, f"no marker found at {expected}"
            assert math.hypot(hit.u - expected[0], hit.v - expected[1]) < 1.0
    world.tool_marker_visible = False
    assert find_marker(camera.render(), radius) is None
    assert find_marker(camera.render()) is None


def test_automatic_calibration_on_the_sim_cell_then_a_pick_succeeds() -> None:
    world = SimWorld(make_scene(5, 6))
    camera = SimCamera(world, fps=None)
    arm = SimArm(world, time_scale=0.001)
    true = camera.mapping()
    radius = TOOL_MARKER_RADIUS_MM * camera.geometry.scale_px_per_mm
    with arm:
        world.tool_marker_visible = True
        pixels, arm_points = [], []
        for x, y in arm_grid(true, camera.width, camera.height, 3):
            arm.move_to(Pose(float(x), float(y), 0.0, 0.0), MoveMode.JUMP)
            hit = find_marker(camera.render(), radius)
            assert hit is not None
            pose = arm.pose()
            pixels.append((hit.u, hit.v))
            arm_points.append((pose.x, pose.y))
        world.tool_marker_visible = False
        fit = fit_planar(pixels, arm_points)
        err = whole_view_error_mm(fit.mapping, true, camera.width, camera.height)
        assert math.sqrt(float(np.mean(err**2))) <= 0.5
        # Pick one part with the fitted calibration: the sim only lets go of it when the jaws
        # are within its tolerances of the part's centre and across its axis.
        part = world.parts[0]
        u, v = true.table_to_pixel([part.center])[0]
        image_angle = camera.renderer().image_angle(part)
        x, y = fit.mapping.pixel_to_table([[u, v]])[0]
        r = gripper_rotation(fit.mapping, u, v, image_angle, arm.limits)
        arm.pick_and_place(
            Pose(float(x), float(y), world.table_z_mm, r),
            Pose(*world.bins[part.category_name][:2], -20.0, r),
            PickParams(grip_z_mm=world.table_z_mm, dwell_s=0.0),
        )
        assert part.id not in {p.id for p in world.parts}
        assert world.bin_counts[part.category_name] == 1
        assert world.gripper in (GripperState.OPEN, GripperState.OFF)
