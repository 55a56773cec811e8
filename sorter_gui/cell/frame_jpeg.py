"""Frames kept in the job records, as JPEG."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import cv2
import numpy as np


def encode_jpeg(image: np.ndarray, quality: int) -> bytes | None:
    """``image`` as JPEG at ``quality``; None when ``quality`` is 0 (keep none) or it fails."""
    if quality <= 0:
        return None
    ok, buf = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, quality])
    return buf.tobytes() if ok else None


def marked_left(image: np.ndarray, left: Sequence[dict[str, Any]]) -> np.ndarray:
    """A copy of ``image`` (BGR) with a box and the reason at each part left (``box`` in px)."""
    out = image.copy()
    scale = max(1.0, image.shape[1] / 640)
    for entry in left:
        x0, y0, x1, y1 = (round(v) for v in entry["box"])
        cv2.rectangle(out, (x0, y0), (x1, y1), (60, 160, 255), max(1, round(2 * scale)))
        cv2.putText(
            out,
            f"{entry['id']}: {entry['reason']}",
            (x0, max(0, y0 - round(4 * scale))),
            cv2.FONT_HERSHEY_SIMPLEX,
            0.4 * scale,
            (60, 160, 255),
            max(1, round(scale)),
        )
    return out
