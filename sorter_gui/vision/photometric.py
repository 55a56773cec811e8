"""Camera-like variation of a finished image: exposure, white balance, focus blur, sensor noise
and the JPEG quality it is stored at. Geometry is untouched, so labels stay exact."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np


@dataclass(frozen=True)
class Photometric:
    """The ranges each image's variation is drawn from."""

    exposure_ev: tuple[float, float] = (-0.6, 0.5)
    white_balance: float = 0.12  # blue and red gains within 1 ± this, green fixed
    blur_chance: float = 0.35
    blur_sigma: tuple[float, float] = (0.4, 1.4)
    noise_sigma: tuple[float, float] = (0.5, 6.0)  # grey levels at mid-grey
    jpeg_quality: tuple[int, int] = (55, 95)


@dataclass(frozen=True)
class CameraLook:
    """One image's drawn variation."""

    gain_bgr: tuple[float, float, float]
    blur_sigma: float
    noise_sigma: float
    jpeg_quality: int

    @classmethod
    def draw(cls, rng: np.random.Generator, ranges: Photometric = Photometric()) -> CameraLook:
        exposure = 2.0 ** float(rng.uniform(*ranges.exposure_ev))
        wb = ranges.white_balance
        blue, red = (float(v) for v in rng.uniform(1.0 - wb, 1.0 + wb, size=2))
        blur = float(rng.uniform(*ranges.blur_sigma)) if rng.random() < ranges.blur_chance else 0.0
        noise = float(rng.uniform(*ranges.noise_sigma))
        quality = int(rng.integers(ranges.jpeg_quality[0], ranges.jpeg_quality[1] + 1))
        return cls((exposure * blue, exposure, exposure * red), blur, noise, quality)

    def apply(self, image: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """``image`` (uint8 BGR) as this camera would have taken it (before JPEG coding)."""
        out = image.astype(np.float32) * np.asarray(self.gain_bgr, np.float32)
        if self.blur_sigma > 0:
            out = cv2.GaussianBlur(out, (0, 0), self.blur_sigma)
        if self.noise_sigma > 0:
            # shot noise grows with the signal: sigma at mid-grey, scaled by sqrt(level / 128)
            level = np.sqrt(np.clip(out, 0, 255) / 128.0) + 0.15
            out += rng.standard_normal(out.shape, dtype=np.float32) * self.noise_sigma * level
        return np.clip(out + 0.5, 0, 255).astype(np.uint8)
