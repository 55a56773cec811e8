"""Drawing saddle marks: a white disc with two opposite black quadrants, the pattern of the
calibration's tool marker (:mod:`sorter_gui.calibration.marker`) and of the table's printed
fiducials. Coverage is computed analytically with 4x4 supersampling (cv2's filled sectors are
off by up to half a pixel, too much for a target whose centre is measured)."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from sorter_gui.sim.geometry import CameraGeometry

#: the simulated cell's printed fiducials (table mm): near each corner of the default camera's
#: view and the middle of its long edges, in the band the placed parts keep clear of (their
#: margin), so a camera bumped well off still sees two of them
DEFAULT_FIDUCIALS_MM: tuple[tuple[float, float], ...] = (
    (292.0, 83.0),
    (290.0, -3.5),
    (287.5, -90.5),
    (150.5, -86.5),
    (153.0, 0.0),
    (155.5, 87.0),
)
DEFAULT_FIDUCIAL_RADIUS_MM = 3.0

#: (x0, y0, covered fraction, white fraction) over a mark's pixel rectangle
MarkPatch = tuple[int, int, np.ndarray, np.ndarray]


def saddle_patch(uv: tuple[float, float], axis: np.ndarray, radius_px: float) -> MarkPatch:
    """A mark centred at pixel ``uv``, its quadrants' edge along the image direction ``axis``,
    the black quadrants ``radius_px`` across and the white rim out to 1.25 times that."""
    r = float(radius_px)
    outer = 1.25 * r
    x0, y0 = math.floor(uv[0] - outer) - 1, math.floor(uv[1] - outer) - 1
    x1, y1 = math.ceil(uv[0] + outer) + 2, math.ceil(uv[1] + outer) + 2
    e1 = np.asarray(axis, dtype=np.float64) / np.linalg.norm(axis)
    n = 4
    sub = (np.arange(n) + 0.5) / n - 0.5
    xs = (np.arange(x0, x1)[:, None] + sub[None, :]).ravel() - uv[0]
    ys = (np.arange(y0, y1)[:, None] + sub[None, :]).ravel() - uv[1]
    dx, dy = xs[None, :], ys[:, None]
    along = dx * e1[0] + dy * e1[1]
    across = -dx * e1[1] + dy * e1[0]
    rr = dx * dx + dy * dy
    black = (rr <= r * r) & (along * across > 0)
    inside = rr <= outer * outer
    shape = (y1 - y0, n, x1 - x0, n)
    cover = inside.reshape(shape).mean(axis=(1, 3)).astype(np.float32)
    dark = black.reshape(shape).mean(axis=(1, 3)).astype(np.float32)
    return x0, y0, cover, cover - dark


def paste_patch(image: np.ndarray, patch: MarkPatch) -> None:
    """Print the mark onto ``image`` (BGR uint8, changed in place), clipped to its edges."""
    x0, y0, cover, white = patch
    h, w = image.shape[:2]
    ph, pw = cover.shape
    cx0, cy0 = max(x0, 0), max(y0, 0)
    cx1, cy1 = min(x0 + pw, w), min(y0 + ph, h)
    if cx1 <= cx0 or cy1 <= cy0:
        return
    sl = (slice(cy0 - y0, cy1 - y0), slice(cx0 - x0, cx1 - x0))
    c, wh = cover[sl][..., None], white[sl][..., None]
    roi = image[cy0:cy1, cx0:cx1].astype(np.float32)
    image[cy0:cy1, cx0:cx1] = np.clip(roi * (1.0 - c) + 255.0 * wh, 0, 255).astype(np.uint8)


def print_fiducials(
    image: np.ndarray,
    geometry: CameraGeometry,
    fiducials_mm: Sequence[tuple[float, float]],
    radius_mm: float,
) -> None:
    """The table's fiducials printed on its surface (``image``: the ideal-pixel background),
    each with its quadrants' edge along the table's +x."""
    for x, y in fiducials_mm:
        uv = geometry.table_to_ideal_pixel([x, y])[0]
        axis = geometry.local_affine(x, y) @ np.array([1.0, 0.0])
        scale = math.sqrt(abs(np.linalg.det(geometry.local_affine(x, y))))
        paste_patch(image, saddle_patch((float(uv[0]), float(uv[1])), axis, radius_mm * scale))
