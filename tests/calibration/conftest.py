"""Ground truth for the calibration tests: pinhole cameras looking at the table plane."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sorter_gui.calibration.mapping import PlanarMapping

WIDTH, HEIGHT = 1280, 1024


def camera_homography(
    yaw_deg: float = 0.0,
    tilt_deg: float = 0.0,
    height_mm: float = 600.0,
    centre_mm: tuple[float, float] = (225.0, 0.0),
    focal_px: float = 4000.0,
) -> np.ndarray:
    """Table (x, y) mm → pixel homography of a camera ``height_mm`` above ``centre_mm``, turned
    ``yaw_deg`` about its optical axis and tilted ``tilt_deg`` about the image u axis."""
    yaw, tilt = math.radians(yaw_deg), math.radians(tilt_deg)
    # Looking straight down: camera x along table -y, camera y along table -x, z down.
    down = np.array([[0.0, -1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
    rz = np.array(
        [[math.cos(yaw), -math.sin(yaw), 0], [math.sin(yaw), math.cos(yaw), 0], [0, 0, 1]]
    )
    rx = np.array(
        [[1, 0, 0], [0, math.cos(tilt), -math.sin(tilt)], [0, math.sin(tilt), math.cos(tilt)]]
    )
    r = rx @ rz @ down  # world → camera
    eye = np.array([centre_mm[0], centre_mm[1], height_mm])
    t = -r @ eye
    k = np.array([[focal_px, 0, WIDTH / 2], [0, focal_px, HEIGHT / 2], [0, 0, 1]])
    h = k @ np.column_stack([r[:, 0], r[:, 1], t])
    return h / h[2, 2]


def truth(**kwargs: float) -> PlanarMapping:
    """The ground-truth pixel → table mapping of :func:`camera_homography`."""
    return PlanarMapping(np.linalg.inv(camera_homography(**kwargs)))


def grid_pixels(n_u: int, n_v: int, margin: float = 0.1) -> np.ndarray:
    u = np.linspace(margin * WIDTH, (1 - margin) * WIDTH, n_u)
    v = np.linspace(margin * HEIGHT, (1 - margin) * HEIGHT, n_v)
    uu, vv = np.meshgrid(u, v)
    return np.column_stack([uu.ravel(), vv.ravel()])


def table_error_mm(fitted: PlanarMapping, true: PlanarMapping, step_px: int = 32) -> np.ndarray:
    """Distance (mm) between the two mappings at pixels all over the image."""
    uu, vv = np.meshgrid(np.arange(0, WIDTH + 1, step_px), np.arange(0, HEIGHT + 1, step_px))
    px = np.column_stack([uu.ravel(), vv.ravel()]).astype(float)
    return np.linalg.norm(fitted.pixel_to_table(px) - true.pixel_to_table(px), axis=1)


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(1234)
