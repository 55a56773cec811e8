"""Turning a pylon grab result into an (H, W, 3) BGR uint8 array.

OpenCV names a Bayer pattern after the second row's first two pixels, pylon after the first
row's, so the names are swapped: pylon ``BayerRG8`` is ``cv2.COLOR_BayerBG2BGR`` and so on.
"""

from __future__ import annotations

from typing import Any

import cv2
import numpy as np
from pypylon import pylon

BAYER_TO_CV2 = {
    "BayerRG": cv2.COLOR_BayerBG2BGR,
    "BayerBG": cv2.COLOR_BayerRG2BGR,
    "BayerGR": cv2.COLOR_BayerGB2BGR,
    "BayerGB": cv2.COLOR_BayerGR2BGR,
}

# pylon pixel type → (pattern or layout, bits per pixel).
_TYPES: dict[int, tuple[str, int]] = {}
for _pattern in BAYER_TO_CV2:
    for _bits in (8, 10, 12, 16):
        _value = getattr(pylon, f"PixelType_{_pattern}{_bits}", None)
        if _value is not None:
            _TYPES[int(_value)] = (_pattern, _bits)
for _name, _layout, _bits in (
    ("Mono8", "Mono", 8),
    ("Mono10", "Mono", 10),
    ("Mono12", "Mono", 12),
    ("Mono16", "Mono", 16),
    ("BGR8packed", "BGR", 8),
    ("RGB8packed", "RGB", 8),
):
    _value = getattr(pylon, f"PixelType_{_name}", None)
    if _value is not None:
        _TYPES[int(_value)] = (_layout, _bits)


def cv2_bayer_code(pylon_format: str) -> int:
    """The OpenCV demosaic code for a pylon Bayer format name such as ``"BayerRG8"``."""
    pattern = pylon_format[:7]
    if pattern not in BAYER_TO_CV2:
        raise ValueError(f"{pylon_format!r} is not a Bayer pixel format")
    return BAYER_TO_CV2[pattern]


def array_to_bgr(raw: np.ndarray, layout: str, bits: int) -> np.ndarray:
    """A fresh BGR uint8 array from a raw image of the given layout (never a view of ``raw``)."""
    if bits > 8:
        # Keep the top 8 of the significant bits, then demosaic at 8 bits as the live view needs.
        raw = (raw >> (bits - 8)).astype(np.uint8)
    if layout in BAYER_TO_CV2:
        return cv2.cvtColor(raw, BAYER_TO_CV2[layout])
    if layout == "Mono":
        return cv2.cvtColor(raw, cv2.COLOR_GRAY2BGR)
    if layout == "BGR":
        return np.array(raw, dtype=np.uint8, copy=True)
    if layout == "RGB":
        return cv2.cvtColor(raw, cv2.COLOR_RGB2BGR)
    raise ValueError(f"unsupported pixel layout {layout!r}")


class ResultConverter:
    """Converts grab results; pixel types it has no fast path for go through pylon's converter."""

    def __init__(self) -> None:
        self._pylon: Any = None
        self._no_fast_path: set[int] = set()

    def to_bgr(self, result: Any) -> np.ndarray:
        pixel_type = int(result.GetPixelType())
        kind = None if pixel_type in self._no_fast_path else _TYPES.get(pixel_type)
        if kind is not None:
            try:
                # Zero-copy view of the pylon buffer: the demosaic writes the only copy we keep.
                with result.GetArrayZeroCopy() as raw:
                    return array_to_bgr(raw, *kind)
            except ValueError:  # pypylon has no numpy view of this layout: use pylon's converter
                self._no_fast_path.add(pixel_type)
        if self._pylon is None:
            self._pylon = pylon.ImageFormatConverter()
            self._pylon.OutputPixelFormat = pylon.PixelType_BGR8packed
        return np.array(self._pylon.Convert(result).GetArray(), copy=True)
