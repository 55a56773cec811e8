"""Ground truth for the calibration tests: pinhole cameras looking at the table plane.

(A plain module, not conftest.py: test folders of other areas have their own conftest.)"""

from __future__ import annotations

import functools
import math

import cv2
import numpy as np

from sorter_gui.calibration.lens import LensModel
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


# --- checkerboard views through a distorting lens ------------------------------------
PATTERN = (9, 6)
SQUARE_MM = 20.0
K = np.array([[1500.0, 0, 646.0], [0, 1500.0, 508.0], [0, 0, 1]])
DIST = np.array([-0.18, 0.09, 0.0, 0.0, 0.0])

BOARD_POSES = [  # (rvec, tvec): board centres spread over a 640x480 view, tilted a little
    (rvec, (cx - 80.0, cy - 50.0, 450.0))
    for cx, cy, rvec in [
        (0, 0, (0.0, 0.0, 0.0)),
        (-75, -55, (0.15, 0.15, 0.1)),
        (75, -55, (0.15, -0.2, -0.1)),
        (-75, 55, (-0.15, 0.15, 0.3)),
        (75, 55, (-0.2, -0.15, -0.2)),
        (0, -60, (0.3, 0.0, 0.0)),
        (-90, 0, (0.0, 0.3, 0.0)),
        (90, 0, (0.0, -0.25, 0.8)),
    ]
]
SMALL = (640, 480)


def small_camera_matrix() -> np.ndarray:
    k = K.copy()
    k[:2] *= SMALL[0] / WIDTH
    return k


@functools.cache
def ideal_of_observed() -> np.ndarray:
    """Where the ideal pinhole camera sees each of 2x2 samples inside every pixel of the small
    distorted view (so the rendered board is anti-aliased)."""
    w, h = SMALL
    offsets = (-0.25, 0.25)
    uu, vv = np.meshgrid(np.arange(2 * w) / 2 + offsets[0], np.arange(2 * h) / 2 + offsets[0])
    observed = np.column_stack([uu.ravel(), vv.ravel()])
    return LensModel(small_camera_matrix(), DIST, SMALL).undistort(observed)


def render_board(ideal: np.ndarray, rvec, tvec) -> np.ndarray:
    """A checkerboard view through the distorting lens."""
    w, h = SMALL
    r, _ = cv2.Rodrigues(np.array(rvec, dtype=np.float64))
    board_to_px = small_camera_matrix() @ np.column_stack([r[:, 0], r[:, 1], np.array(tvec)])
    b = np.hstack([ideal, np.ones((len(ideal), 1))]) @ np.linalg.inv(board_to_px).T
    bx, by = b[:, 0] / b[:, 2] / SQUARE_MM + 1, b[:, 1] / b[:, 2] / SQUARE_MM + 1
    inside = (bx >= 0) & (bx < PATTERN[0] + 1) & (by >= 0) & (by < PATTERN[1] + 1)
    dark = ((np.floor(bx) + np.floor(by)) % 2 == 0) & inside
    fine = np.where(dark, 30.0, 225.0).reshape(2 * h, 2 * w)
    grey = fine.reshape(h, 2, w, 2).mean(axis=(1, 3)).astype(np.uint8)
    return cv2.cvtColor(grey, cv2.COLOR_GRAY2BGR)
