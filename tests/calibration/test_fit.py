from __future__ import annotations

import numpy as np
import pytest
from calibration_truth import grid_pixels, table_error_mm, truth

from sorter_gui.calibration.fit import CalibrationError, fit_planar


@pytest.mark.parametrize(("yaw", "tilt"), [(0, 0), (37, 0), (-120, 12), (90, 25)])
def test_noise_free_points_recover_the_mapping_exactly(yaw: float, tilt: float) -> None:
    true = truth(yaw_deg=yaw, tilt_deg=tilt)
    px = grid_pixels(3, 3)
    fit = fit_planar(px, true.pixel_to_table(px))
    assert fit.rms_mm < 1e-4
    assert fit.loo_rms_mm is not None and fit.loo_rms_mm < 1e-4
    assert table_error_mm(fit.mapping, true).max() < 1e-4
    assert not fit.outliers.any()


def test_nine_points_with_half_pixel_noise_stay_within_half_a_millimetre(rng) -> None:
    true = truth(yaw_deg=23, tilt_deg=8)
    px = grid_pixels(3, 3)
    worst = 0.0
    for _ in range(20):
        fit = fit_planar(px + rng.normal(0, 0.5, px.shape), true.pixel_to_table(px))
        err = table_error_mm(fit.mapping, true)
        worst = max(worst, float(np.sqrt(np.mean(err**2))))
    assert worst <= 0.5


def test_held_out_error_is_larger_than_the_fit_error_with_noise(rng) -> None:
    true = truth(yaw_deg=10, tilt_deg=5)
    px = grid_pixels(3, 3)
    fit = fit_planar(px + rng.normal(0, 1.0, px.shape), true.pixel_to_table(px))
    assert fit.loo_rms_mm is not None
    assert fit.loo_rms_mm > fit.rms_mm > 0
    assert fit.max_mm >= fit.rms_mm
    assert "leave-one-out" in fit.summary()


def test_a_wrongly_paired_point_is_flagged_and_left_out() -> None:
    true = truth(yaw_deg=15, tilt_deg=10)
    px = grid_pixels(3, 3)
    xy = true.pixel_to_table(px)
    xy[4] += (8.0, -5.0)
    fit = fit_planar(px, xy, ransac_threshold_mm=2.0)
    assert fit.outliers.tolist() == [i == 4 for i in range(9)]
    assert fit.residuals_mm[4] == pytest.approx(np.hypot(8, 5), abs=1e-3)
    assert fit.rms_mm < 1e-4  # the other eight agree exactly
    assert np.isnan(fit.loo_mm[4])
    assert "outlier: point 4" in fit.summary()


def test_affine_model_fits_a_square_camera_and_is_worse_on_a_tilted_one() -> None:
    px = grid_pixels(3, 3)
    square = truth(yaw_deg=40)
    fit = fit_planar(px, square.pixel_to_table(px), model="affine")
    assert fit.model == "affine"
    assert table_error_mm(fit.mapping, square).max() < 1e-4
    tilted = truth(yaw_deg=40, tilt_deg=20)
    affine = fit_planar(px, tilted.pixel_to_table(px), model="affine", ransac_threshold_mm=50)
    homography = fit_planar(px, tilted.pixel_to_table(px))
    assert affine.rms_mm > 0.5 > 1e-4 > homography.rms_mm


def test_affine_works_from_three_points() -> None:
    px = np.array([[100.0, 100], [1100, 150], [500, 900]])
    true = truth(yaw_deg=-30)
    fit = fit_planar(px, true.pixel_to_table(px), model="affine")
    assert table_error_mm(fit.mapping, true).max() < 1e-4
    assert fit.loo_rms_mm is None  # two points cannot fit an affine map


@pytest.mark.parametrize(
    ("pixels", "message"),
    [
        ([[0, 0], [100, 0], [0, 100]], "at least 4 point pairs"),
        ([[0, 0], [100, 0], [200, 0], [300, 1], [400, 0]], "on one line"),
        ([[0, 0], [500, 0], [0, 400], [500, 400], [500.2, 400.1]], "coincide"),
        ([[0, 0], [100, 50], [200, 100], [300, 150], [400, 200], [0, 900]], "do not determine"),
        ([[0, 0], [1, np.nan], [0, 5], [5, 5]], "not a finite number"),
    ],
)
def test_degenerate_point_sets_are_refused(pixels: list, message: str) -> None:
    px = np.asarray(pixels, dtype=float)
    xy = truth(yaw_deg=5).pixel_to_table(np.nan_to_num(px))
    with pytest.raises(CalibrationError, match=message):
        fit_planar(px, xy)


def test_mismatched_counts_and_bad_arguments_are_refused() -> None:
    px = grid_pixels(3, 3)
    xy = truth().pixel_to_table(px)
    with pytest.raises(CalibrationError, match="9 pixel points but 8 arm points"):
        fit_planar(px, xy[:8])
    with pytest.raises(CalibrationError, match="model must be one of"):
        fit_planar(px, xy, model="spline")
    with pytest.raises(CalibrationError, match="threshold must be > 0"):
        fit_planar(px, xy, ransac_threshold_mm=0)
    with pytest.raises(CalibrationError, match=r"\[a, b\] pairs"):
        fit_planar([1, 2, 3], xy)


def test_arm_points_in_a_scrambled_order_are_refused() -> None:
    px = grid_pixels(3, 3)
    xy = truth(yaw_deg=12).pixel_to_table(px)
    scrambled = xy[[8, 6, 7, 0, 5, 1, 4, 2, 3]]
    with pytest.raises(CalibrationError, match="paired"):
        fit_planar(px, scrambled, ransac_threshold_mm=1.0)


def test_gripper_offset_is_carried_into_the_mapping() -> None:
    px = grid_pixels(3, 3)
    fit = fit_planar(px, truth().pixel_to_table(px), gripper_offset_deg=12.5)
    assert fit.mapping.gripper_offset_deg == 12.5
