"""Frames kept in the job records, as JPEG."""

from __future__ import annotations

import cv2
import numpy as np


def encode_jpeg(image: np.ndarray, quality: int) -> bytes | None:
    """``image`` as JPEG at ``quality``; None when ``quality`` is 0 (keep none) or it fails."""
    if quality <= 0:
        return None
    ok, buf = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, quality])
    return buf.tobytes() if ok else None
