"""Frame hand-over between threads: the latest-frame slot, display previews and an fps meter."""

from __future__ import annotations

import collections
import math
import threading
import time
from dataclasses import dataclass

import cv2
import numpy as np

from sorter_gui.hardware.camera import Frame


@dataclass(frozen=True)
class Preview:
    """A display-sized copy of a frame (BGR, contiguous), made in the camera thread.

    ``scale`` is preview pixels per frame pixel; overlays stay in frame pixels."""

    image: np.ndarray
    scale: float
    frame_id: int
    timestamp_s: float
    frame_width: int
    frame_height: int


def make_preview(frame: Frame, max_width: int) -> Preview:
    """Shrink by a whole factor (the smallest that fits ``max_width``): OpenCV's area
    resampling is ~10x faster for whole factors than for arbitrary ones."""
    image = frame.image
    factor = max(1, math.ceil(frame.width / max_width))
    scale = 1.0 / factor
    if factor > 1:
        image = cv2.resize(image, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
        scale = image.shape[1] / frame.width
    return Preview(
        np.ascontiguousarray(image),
        scale,
        frame.frame_id,
        frame.timestamp_s,
        frame.width,
        frame.height,
    )


class LatestFrame:
    """Holds the newest frame; readers may wait for one taken after a given time."""

    def __init__(self) -> None:
        self._cond = threading.Condition()
        self._frame: Frame | None = None

    def put(self, frame: Frame) -> None:
        with self._cond:
            self._frame = frame
            self._cond.notify_all()

    def latest(self) -> Frame | None:
        with self._cond:
            return self._frame

    def wait_after(self, after_s: float, timeout_s: float) -> Frame:
        """The first frame with ``timestamp_s >= after_s``; ``TimeoutError`` if none comes."""
        deadline = time.monotonic() + timeout_s
        with self._cond:
            while self._frame is None or self._frame.timestamp_s < after_s:
                left = deadline - time.monotonic()
                if left <= 0:
                    raise TimeoutError(f"no camera frame within {timeout_s:.1f} s")
                self._cond.wait(left)
            return self._frame


class RateMeter:
    """Events per second over a sliding window (thread-safe)."""

    def __init__(self, window_s: float = 2.0) -> None:
        self._window = window_s
        self._times: collections.deque[float] = collections.deque()
        self._lock = threading.Lock()

    def tick(self, t: float | None = None) -> None:
        now = time.monotonic() if t is None else t
        with self._lock:
            self._times.append(now)
            while self._times and now - self._times[0] > self._window:
                self._times.popleft()

    def rate(self) -> float:
        now = time.monotonic()
        with self._lock:
            while self._times and now - self._times[0] > self._window:
                self._times.popleft()
            if len(self._times) < 2:
                return 0.0
            span = self._times[-1] - self._times[0]
            return (len(self._times) - 1) / span if span > 0 else 0.0
