"""The renderer shared by the simulated camera and the synthetic dataset.

A part becomes a :class:`Sprite`: its canonical drawing (``looks.py``) warped into the image by
an affine map from part-frame millimetres to pixels, with a soft shadow, stored premultiplied so
that compositing is one multiply-add per pixel of the sprite. Backgrounds and lighting are built
once per image (synthetic samples) or once per camera (live frames).

Pixel conventions: affine maps and homographies use pixel-centre coordinates (pixel (i, j) is
centred on (i, j), as OpenCV does); label boxes use COCO's (pixel i spans [i, i + 1)).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
from scipy.special import ndtri

from sorter_gui.sim.looks import PartLook, draw_canonical

BACKGROUNDS: tuple[str, ...] = ("mat", "wood", "paper", "foam")
# the normal distribution's quantiles at 256 levels: uniform bytes → Gaussian noise, cheaply
_NORMAL_LUT = ndtri((np.arange(256) + 0.5) / 256).astype(np.float32)


@dataclass(frozen=True)
class Shadow:
    """A soft drop shadow: offset (pixels), strength (0..1) and blur (sigma, pixels)."""

    dx: float = 3.0
    dy: float = 3.0
    strength: float = 0.38
    blur: float = 2.0


@dataclass
class Sprite:
    """A part ready to paste: premultiplied colour and total coverage (part + shadow) in the
    image rectangle starting at (x0, y0). ``part_alpha`` is the part's own coverage."""

    x0: int
    y0: int
    colour: np.ndarray  # (h, w, 3) float32, premultiplied
    alpha: np.ndarray  # (h, w) float32
    part_alpha: np.ndarray  # (h, w) float32

    def mask(self, threshold: float = 0.5) -> np.ndarray:
        return self.part_alpha > threshold

    def bbox_xyxy(
        self, threshold: float = 0.5, mask: np.ndarray | None = None
    ) -> tuple[float, float, float, float] | None:
        """The part's drawn extent (or that of ``mask``, in sprite coordinates) in COCO
        pixel-edge coordinates (unclipped), or None when empty."""
        ys, xs = np.nonzero(self.mask(threshold) if mask is None else mask)
        if len(xs) == 0:
            return None
        return (
            float(self.x0 + xs.min()),
            float(self.y0 + ys.min()),
            float(self.x0 + xs.max() + 1),
            float(self.y0 + ys.max() + 1),
        )

    def outline_points(self, threshold: float = 0.5, mask: np.ndarray | None = None) -> np.ndarray:
        """Pixel centres (N, 2) of the part's coverage mask (or ``mask``), in image coordinates."""
        ys, xs = np.nonzero(self.mask(threshold) if mask is None else mask)
        return np.column_stack([xs + self.x0, ys + self.y0]).astype(np.float64)


def visible_masks(sprites: list[Sprite], threshold: float = 0.5) -> list[np.ndarray]:
    """Each sprite's part pixels not covered by a part pasted after it (sprite coordinates)."""
    full = [s.mask(threshold) for s in sprites]
    visible = [m.copy() for m in full]
    for i, a in enumerate(sprites):
        ah, aw = full[i].shape
        for b, mb in zip(sprites[i + 1 :], full[i + 1 :], strict=True):
            bh, bw = mb.shape
            x0, y0 = max(a.x0, b.x0), max(a.y0, b.y0)
            x1, y1 = min(a.x0 + aw, b.x0 + bw), min(a.y0 + ah, b.y0 + bh)
            if x1 <= x0 or y1 <= y0:
                continue
            cover = mb[y0 - b.y0 : y1 - b.y0, x0 - b.x0 : x1 - b.x0]
            visible[i][y0 - a.y0 : y1 - a.y0, x0 - a.x0 : x1 - a.x0] &= ~cover
    return visible


def part_affine(center_px: tuple[float, float], axis_px_per_mm: np.ndarray) -> np.ndarray:
    """2x3 map part-frame mm → image px from the centre and the 2x2 linear part."""
    m = np.asarray(axis_px_per_mm, dtype=np.float64).reshape(2, 2)
    return np.hstack([m, np.asarray(center_px, dtype=np.float64).reshape(2, 1)])


def image_axis_matrix(image_angle_deg: float, px_per_mm: float) -> np.ndarray:
    """Linear part of a part drawn at ``image_angle_deg`` (CCW on screen) and scale."""
    a = math.radians(image_angle_deg)
    c, s = math.cos(a), math.sin(a)
    return px_per_mm * np.array([[c, s], [-s, c]])


def make_sprite(
    look: PartLook,
    affine: np.ndarray,
    shadow: Shadow | None = Shadow(),
    supersample: float = 2.0,
) -> Sprite:
    """Warp ``look`` into the image through ``affine`` (2x3, part mm → image px)."""
    a = np.asarray(affine, dtype=np.float64)
    m, t = a[:, :2], a[:, 2]
    scale = math.sqrt(abs(np.linalg.det(m)))
    ss = supersample if scale * supersample >= 4.0 else 4.0 / max(scale, 1e-6)
    ppm = scale * ss
    colour, alpha, origin = draw_canonical(look, ppm)
    if ss > 1.2:
        sigma = 0.45 * ss
        colour = cv2.GaussianBlur(colour, (0, 0), sigma)
        alpha = cv2.GaussianBlur(alpha, (0, 0), sigma)
    # canonical pixel centre c → mm: (c - o') / ppm with o' = origin - 0.5
    o = np.asarray(origin) - 0.5
    lin = m / ppm
    off = t - lin @ o
    h, w = alpha.shape
    corners = np.array([[0, 0], [w, 0], [0, h], [w, h]], np.float64) - 0.5
    img_c = corners @ lin.T + off
    margin = 2
    if shadow is not None:
        margin += math.ceil(max(abs(shadow.dx), abs(shadow.dy)) + 3 * shadow.blur)
    x0 = math.floor(img_c[:, 0].min()) - margin
    y0 = math.floor(img_c[:, 1].min()) - margin
    x1 = math.ceil(img_c[:, 0].max()) + margin + 1
    y1 = math.ceil(img_c[:, 1].max()) + margin + 1
    warp = np.hstack([lin, (off - np.array([x0, y0])).reshape(2, 1)])
    src = np.dstack([colour, alpha])
    out = cv2.warpAffine(
        src, warp, (x1 - x0, y1 - y0), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT
    )
    col = np.ascontiguousarray(out[..., :3])
    pa = np.clip(out[..., 3], 0.0, 1.0)
    total = pa
    if shadow is not None and shadow.strength > 0:
        shift = np.array([[1.0, 0.0, shadow.dx], [0.0, 1.0, shadow.dy]])
        sh = cv2.warpAffine(pa, shift, (pa.shape[1], pa.shape[0]))
        if shadow.blur > 0:
            sh = cv2.GaussianBlur(sh, (0, 0), shadow.blur)
        sh *= shadow.strength
        total = pa + (1.0 - pa) * sh
    return Sprite(x0, y0, col, total.astype(np.float32), pa)


def composite(image: np.ndarray, sprite: Sprite, light: float = 1.0) -> None:
    """Paste ``sprite`` onto the uint8 BGR ``image`` in place (clipped to the image)."""
    hh, ww = image.shape[:2]
    sh, sw = sprite.alpha.shape
    x0, y0 = max(sprite.x0, 0), max(sprite.y0, 0)
    x1, y1 = min(sprite.x0 + sw, ww), min(sprite.y0 + sh, hh)
    if x1 <= x0 or y1 <= y0:
        return
    sx, sy = x0 - sprite.x0, y0 - sprite.y0
    a = sprite.alpha[sy : sy + (y1 - y0), sx : sx + (x1 - x0), None]
    c = sprite.colour[sy : sy + (y1 - y0), sx : sx + (x1 - x0)]
    roi = image[y0:y1, x0:x1].astype(np.float32)
    out = roi * (1.0 - a) + c * light
    image[y0:y1, x0:x1] = np.clip(out, 0, 255).astype(np.uint8)


# --- backgrounds and light ------------------------------------------------------------


def _low_freq(rng: np.random.Generator, w: int, h: int, cell: int) -> np.ndarray:
    small = rng.random((h // cell + 3, w // cell + 3)).astype(np.float32)
    big = cv2.resize(small, ((w // cell + 3) * cell, (h // cell + 3) * cell), cv2.INTER_CUBIC)
    return big[cell : cell + h, cell : cell + w]


def _gain(image: np.ndarray, gain: np.ndarray) -> np.ndarray:
    """Multiply a uint8 BGR image by a float32 (H, W) field, saturating."""
    return cv2.multiply(image, cv2.merge([gain, gain, gain]), dtype=cv2.CV_8U)


def _speckle(rng: np.random.Generator, w: int, h: int, sigma: float) -> np.ndarray:
    """Grey (H, W, 3) float32 noise of ``sigma`` levels, the same in every channel."""
    n = cv2.LUT(rng.integers(0, 256, (h, w), dtype=np.uint8), _NORMAL_LUT * np.float32(sigma))
    return cv2.merge([n, n, n])


def make_background(
    kind: str,
    width: int,
    height: int,
    rng: np.random.Generator,
    px_per_mm: float = 6.9,
    light: np.ndarray | None = None,
) -> np.ndarray:
    """A table surface: ``mat`` (cutting mat with grid), ``wood``, ``paper`` or ``foam``, lit
    by the (H, W) float32 ``light`` field when given."""
    if kind not in BACKGROUNDS:
        raise ValueError(f"unknown background {kind!r}; expected one of {', '.join(BACKGROUNDS)}")
    w, h = int(width), int(height)
    gain = np.ones((h, w), np.float32) if light is None else light.astype(np.float32, copy=True)
    if kind == "mat":
        bases = [(70, 112, 52), (96, 84, 60), (60, 60, 62), (120, 100, 70)]
        base = np.array(bases[int(rng.integers(len(bases)))], np.float32) * rng.uniform(0.85, 1.15)
        img = np.empty((h, w, 3), np.uint8)
        img[:] = np.clip(base, 0, 255).astype(np.uint8)
        pitch = 10.0 * px_per_mm * rng.uniform(0.95, 1.05)
        off = rng.uniform(0, pitch, 2)
        line = np.clip(base * 1.45 + 25, 0, 255).astype(np.uint8)
        thick = max(1, round(px_per_mm * 0.18))
        for x in np.arange(off[0], w, pitch):
            img[:, int(x) : int(x) + thick] = line
        for y in np.arange(off[1], h, pitch):
            img[int(y) : int(y) + thick, :] = line
        gain *= 0.94 + 0.12 * _low_freq(rng, w, h, 48)
    elif kind == "wood":
        base = np.array([60, 110, 165], np.float32) * rng.uniform(0.7, 1.2)
        img = np.empty((h, w, 3), np.uint8)
        img[:] = np.clip(base, 0, 255).astype(np.uint8)
        along_rows = rng.random() < 0.5
        n = h if along_rows else w
        # fine streaks across the grain, plus slowly wandering growth rings
        streaks = cv2.GaussianBlur(rng.random((n, 1)).astype(np.float32), (1, 0), 1.2).ravel()
        ring = np.arange(n, dtype=np.float32)
        if along_rows:
            coord = ring[:, None] + _low_freq(rng, w, h, 160) * 25.0
            fine = streaks[:, None]
        else:
            coord = ring[None, :] + _low_freq(rng, w, h, 160) * 25.0
            fine = streaks[None, :]
        freq = np.float32(rng.uniform(0.03, 0.08))
        grain = 0.6 * np.sin(coord * freq) + 0.8 * (fine - 0.5)
        gain *= 0.93 + 0.15 * grain
    elif kind == "paper":
        base = np.array([228, 232, 236], np.float32) * rng.uniform(0.88, 1.0)
        img = np.empty((h, w, 3), np.uint8)
        img[:] = np.clip(base, 0, 255).astype(np.uint8)
        gain *= 0.96 + 0.05 * _low_freq(rng, w, h, 40)
        img = cv2.add(img, _speckle(rng, w, h, 3.0), dtype=cv2.CV_8U)
    else:  # foam: dark antistatic foam, fine speckle
        base = np.array([45, 45, 48], np.float32) * rng.uniform(0.8, 1.4)
        img = np.empty((h, w, 3), np.uint8)
        img[:] = np.clip(base, 0, 255).astype(np.uint8)
        img = cv2.add(img, _speckle(rng, w, h, 4.0), dtype=cv2.CV_8U)
    return _gain(img, gain)


@dataclass(frozen=True)
class Lighting:
    """A smooth illumination field: a linear gradient plus a vignette, about 1 at the centre."""

    gradient: tuple[float, float] = (0.08, -0.05)  # change across the full width / height
    vignette: float = 0.12
    level: float = 1.0

    @staticmethod
    def random(rng: np.random.Generator) -> Lighting:
        return Lighting(
            (float(rng.uniform(-0.2, 0.2)), float(rng.uniform(-0.2, 0.2))),
            float(rng.uniform(0.0, 0.25)),
            float(rng.uniform(0.8, 1.15)),
        )

    def at(self, u: float, v: float, width: int, height: int) -> float:
        x = (u - width / 2) / width
        y = (v - height / 2) / height
        return self.level * (
            1 + self.gradient[0] * x + self.gradient[1] * y - self.vignette * 2 * (x * x + y * y)
        )

    def field(self, width: int, height: int) -> np.ndarray:
        """The (H, W) float32 field; smooth, so it is computed on a coarse grid and resized."""
        gw, gh = min(width, 64), min(height, 64)
        # coarse samples at the pixel centres the resize maps them to
        x = ((np.arange(gw, dtype=np.float32) + 0.5) * width / gw - 0.5 - width / 2) / width
        y = ((np.arange(gh, dtype=np.float32) + 0.5) * height / gh - 0.5 - height / 2) / height
        f = (
            1
            + self.gradient[0] * x[None, :]
            + self.gradient[1] * y[:, None]
            - self.vignette * 2 * (x[None, :] ** 2 + y[:, None] ** 2)
        )
        coarse = (self.level * f).astype(np.float32)
        return cv2.resize(coarse, (width, height), interpolation=cv2.INTER_LINEAR)


def apply_lighting(image: np.ndarray, lighting: Lighting) -> np.ndarray:
    return _gain(image, lighting.field(image.shape[1], image.shape[0]))


def add_noise(image: np.ndarray, sigma: float, rng: np.random.Generator) -> np.ndarray:
    """Gaussian sensor noise of ``sigma`` grey levels (quantised to 256 levels of the normal)."""
    if sigma <= 0:
        return image
    noise = cv2.LUT(rng.integers(0, 256, image.shape, dtype=np.uint8), _NORMAL_LUT * sigma)
    return cv2.add(image, noise, dtype=cv2.CV_8U)


class NoiseBank:
    """A few precomputed sensor-noise fields, cycled per frame (live frames stay cheap)."""

    # one field a little larger than the frame; each frame uses it at another offset
    _PAD = 7

    def __init__(self, width: int, height: int, sigma: float, seed: int = 0) -> None:
        self.sigma = sigma
        self.width, self.height = width, height
        self._pos: np.ndarray | None = None
        self._neg: np.ndarray | None = None
        if sigma <= 0:
            return
        rng = np.random.default_rng(seed)
        shape = (height + self._PAD, width + self._PAD, 3)
        n = np.round(rng.standard_normal(shape, dtype=np.float32) * sigma)
        self._pos = np.clip(n, 0, 255).astype(np.uint8)
        self._neg = np.clip(-n, 0, 255).astype(np.uint8)

    def apply(self, image: np.ndarray, index: int) -> np.ndarray:
        if self._pos is None or self._neg is None:
            return image
        dx, dy = (index * 3) % self._PAD, (index * 5) % self._PAD
        h, w = image.shape[:2]
        cv2.add(image, self._pos[dy : dy + h, dx : dx + w], dst=image)
        cv2.subtract(image, self._neg[dy : dy + h, dx : dx + w], dst=image)
        return image
