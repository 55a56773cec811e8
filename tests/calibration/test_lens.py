from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
from calibration_truth import (
    BOARD_POSES,
    DIST,
    HEIGHT,
    PATTERN,
    SMALL,
    SQUARE_MM,
    WIDTH,
    K,
    grid_pixels,
    ideal_of_observed,
    render_board,
    small_camera_matrix,
    table_error_mm,
    truth,
)

from sorter_gui.calibration.fit import fit_planar
from sorter_gui.calibration.lens import (
    LensCalibrationError,
    LensModel,
    calibrate_from_corners,
    calibrate_from_images,
    checkerboard_object_points,
    find_checkerboard,
    load_lens,
    save_lens,
)
from sorter_gui.calibration.mapping import PlanarMapping, apply_homography

POSES = [  # (rvec, tvec) of the board in front of the camera
    ((0.0, 0.0, 0.0), (-80.0, -50.0, 600.0)),
    ((0.35, 0.0, 0.1), (-120.0, -40.0, 550.0)),
    ((-0.3, 0.25, 0.0), (0.0, -90.0, 650.0)),
    ((0.1, -0.4, -0.2), (-60.0, 10.0, 500.0)),
    ((0.2, 0.3, 0.5), (-150.0, -120.0, 700.0)),
    ((-0.25, -0.2, 1.2), (40.0, -60.0, 620.0)),
]


def true_lens() -> LensModel:
    return LensModel(K, DIST, (WIDTH, HEIGHT))


def projected_corners() -> list[np.ndarray]:
    obj = checkerboard_object_points(PATTERN, SQUARE_MM)
    views = []
    for rvec, tvec in POSES:
        pts, _ = cv2.projectPoints(obj, np.array(rvec), np.array(tvec), K, DIST)
        views.append(pts.reshape(-1, 2))
    return views


def test_distort_and_undistort_are_inverse() -> None:
    lens = true_lens()
    pts = grid_pixels(7, 6, margin=0.0)
    assert np.abs(lens.undistort(lens.distort(pts)) - pts).max() < 1e-6
    assert np.abs(lens.distort(pts) - pts).max() > 10  # the distortion is not small


def test_calibrate_camera_recovers_the_lens_from_corner_views() -> None:
    lens = calibrate_from_corners(projected_corners(), PATTERN, SQUARE_MM, (WIDTH, HEIGHT))
    assert lens.rms_px is not None and lens.rms_px < 1e-3
    assert lens.views == len(POSES)
    pts = grid_pixels(9, 7, margin=0.0)
    assert np.abs(lens.undistort(pts) - true_lens().undistort(pts)).max() < 0.05


def test_planar_fit_with_lens_correction_recovers_a_distorted_view(rng) -> None:
    lens = calibrate_from_corners(projected_corners(), PATTERN, SQUARE_MM, (WIDTH, HEIGHT))
    ideal = truth(yaw_deg=15, tilt_deg=5)
    seen_truth = PlanarMapping(ideal.pixel_to_table_h, lens=true_lens())
    px = grid_pixels(4, 4)
    xy = seen_truth.pixel_to_table(px)
    corrected = fit_planar(px, xy, lens=lens)
    plain = fit_planar(px, xy, ransac_threshold_mm=100)
    err_corrected = table_error_mm(corrected.mapping, seen_truth)
    err_plain = table_error_mm(plain.mapping, seen_truth)
    assert err_corrected.max() < 0.1
    assert err_plain.max() > 10 * err_corrected.max()
    # table → pixel goes back through the lens
    back = corrected.mapping.table_to_pixel(corrected.mapping.pixel_to_table(px))
    assert np.abs(back - px).max() < 1e-4


def test_lens_model_from_rendered_checkerboard_images(tmp_path: Path) -> None:
    images = [render_board(ideal_of_observed(), rvec, tvec) for rvec, tvec in BOARD_POSES]
    corners = [c for c in (find_checkerboard(im, PATTERN) for im in images) if c is not None]
    assert len(corners) >= 6
    images.append(np.full((SMALL[1], SMALL[0], 3), 128, np.uint8))  # no board: skipped
    assert find_checkerboard(images[-1], PATTERN) is None
    lens = calibrate_from_images(images, PATTERN, SQUARE_MM)
    assert lens.views == len(corners)
    assert lens.rms_px is not None and lens.rms_px < 0.3
    assert lens.dist_coeffs[0] == pytest.approx(DIST[0], abs=0.02)
    # Where the boards were, the fitted lens straightens the view as the true one does: the two
    # undistorted point sets differ only by a homography (which the planar fit absorbs).
    seen = np.vstack(corners)
    ours = lens.undistort(seen)
    ideal = LensModel(small_camera_matrix(), DIST, SMALL).undistort(seen)
    h, _ = cv2.findHomography(ours, ideal, 0)
    assert np.abs(apply_homography(h, ours) - ideal).max() < 0.3
    path = save_lens(tmp_path / "lens.json", lens)
    back = load_lens(path)
    assert np.allclose(back.camera_matrix, lens.camera_matrix)
    assert back.image_size == SMALL


def test_too_few_views_and_bad_lens_files_are_refused(tmp_path: Path) -> None:
    with pytest.raises(LensCalibrationError, match="at least 3"):
        calibrate_from_corners(projected_corners()[:2], PATTERN, SQUARE_MM, (WIDTH, HEIGHT))
    with pytest.raises(LensCalibrationError, match="expected 54 corners"):
        calibrate_from_corners(
            [c[:50] for c in projected_corners()], PATTERN, SQUARE_MM, (WIDTH, HEIGHT)
        )
    (tmp_path / "lens.json").write_text('{"format": "sorter-lens", "camera_matrix": [[1]]}')
    with pytest.raises(LensCalibrationError, match=r"lens.json: key 'dist_coeffs' is missing"):
        load_lens(tmp_path / "lens.json")
    with pytest.raises(ValueError, match="dist_coeffs"):
        LensModel(K, [0.1, 0.2, 0.3], (WIDTH, HEIGHT))
