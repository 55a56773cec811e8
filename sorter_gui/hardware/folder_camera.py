"""FolderCamera: recorded frames (a folder of images or a video file) played as a live camera.

Played at a set rate it behaves like a free-running camera with ``LatestImageOnly``: frames
are "produced" at ``start + k / fps`` whether anyone grabs them or not, ``grab`` returns the
newest one and ``skipped`` counts the ones a slow consumer missed. With ``fps=None`` every
frame is delivered in order, as fast as it is grabbed (offline processing).
"""

from __future__ import annotations

import logging
import re
import threading
import time
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from sorter_gui.config import CameraConfig
from sorter_gui.fileio import IMAGE_SUFFIXES, is_image_file
from sorter_gui.hardware.backend import BackendContext
from sorter_gui.hardware.camera import Camera, CameraError, Frame

log = logging.getLogger(__name__)

VIDEO_SUFFIXES = frozenset({".avi", ".mp4", ".mkv", ".mov", ".m4v", ".mpg", ".mpeg", ".webm"})


class EndOfRecording(CameraError):
    """A non-looping FolderCamera has delivered its last frame."""


def natural_key(path: Path) -> list[object]:
    """Sort key that puts ``frame2.png`` before ``frame10.png``."""
    return [int(part) if part.isdigit() else part.lower() for part in re.split(r"(\d+)", path.name)]


def list_images(folder: Path) -> list[Path]:
    return sorted(
        (p for p in folder.iterdir() if p.is_file() and is_image_file(p)),
        key=natural_key,
    )


class _ImageSequence:
    def __init__(self, paths: list[Path]) -> None:
        self.paths = paths

    def __len__(self) -> int:
        return len(self.paths)

    def read(self, index: int) -> tuple[np.ndarray | None, str]:
        path = self.paths[index]
        return cv2.imread(str(path), cv2.IMREAD_COLOR), path.name

    def close(self) -> None:
        pass


class _VideoSequence:
    """Sequential decoding; a seek happens only when looping back or jumping."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self._cap = cv2.VideoCapture(str(path))
        if not self._cap.isOpened():
            raise CameraError(f"{path}: cannot open as a video (is it a video file?)")
        count = int(self._cap.get(cv2.CAP_PROP_FRAME_COUNT))
        if count <= 0:  # some containers do not say; count by decoding once
            count = 0
            while self._cap.grab():
                count += 1
            self._cap.set(cv2.CAP_PROP_POS_FRAMES, 0)
        if count <= 0:
            raise CameraError(f"{path}: the video has no frames")
        self._count = count
        self._position = 0
        self.native_fps = float(self._cap.get(cv2.CAP_PROP_FPS) or 0.0)

    def __len__(self) -> int:
        return self._count

    def read(self, index: int) -> tuple[np.ndarray | None, str]:
        if index < self._position or index - self._position > 30:
            self._cap.set(cv2.CAP_PROP_POS_FRAMES, index)
            self._position = index
        while self._position < index:
            self._cap.grab()
            self._position += 1
        ok, image = self._cap.read()
        self._position += 1
        return (image if ok else None), f"{self.path.name}#{index}"

    def close(self) -> None:
        self._cap.release()


class FolderCamera(Camera):
    """Plays ``source`` (a folder of images in natural name order, one image, or a video).

    Parameters
    ----------
    source:
        Folder, image file or video file.
    fps:
        Playback rate in frames per second; None delivers every frame at the consumer's pace.
    loop:
        Start again after the last frame; otherwise ``grab`` raises :class:`EndOfRecording`.
    """

    name = "folder"

    def __init__(self, source: str | Path, *, fps: float | None = 17.0, loop: bool = True) -> None:
        if fps is not None and not fps > 0:
            raise ValueError(f"FolderCamera fps: expected a positive number or None, got {fps!r}")
        self.source = Path(source)
        self.fps = fps
        self.loop = loop
        self._frames: _ImageSequence | _VideoSequence | None = None
        self._closed = threading.Event()
        self._lock = threading.Lock()
        self._start = 0.0
        self._last = -1  # index (in the endless sequence) of the last frame taken
        self._last_delivered = -1
        self.failed = 0

    @property
    def is_open(self) -> bool:
        return self._frames is not None

    def open(self) -> None:
        if self._frames is not None:
            return
        self._frames = self._open_source()
        self._closed.clear()
        self._last = self._last_delivered = -1
        self._start = time.monotonic()
        log.info(
            "folder camera: %d frames from %s at %s fps",
            len(self._frames),
            self.source,
            self.fps or "consumer's",
        )

    def _open_source(self) -> _ImageSequence | _VideoSequence:
        src = self.source
        if not src.exists():
            raise CameraError(
                f"{src}: no such folder or file (expected a folder of images or a video)"
            )
        if src.is_dir():
            paths = list_images(src)
            if not paths:
                raise CameraError(
                    f"{src}: no images in the folder (expected files ending in "
                    f"{', '.join(sorted(IMAGE_SUFFIXES))})"
                )
            return _ImageSequence(paths)
        if is_image_file(src):
            return _ImageSequence([src])
        if src.suffix.lower() in VIDEO_SUFFIXES:
            return _VideoSequence(src)
        raise CameraError(f"{src}: not an image or video file (suffix {src.suffix!r})")

    def close(self) -> None:
        self._closed.set()
        with self._lock:
            if self._frames is not None:
                self._frames.close()
                self._frames = None

    def _due_index(self, now: float) -> int:
        assert self.fps is not None
        return int((now - self._start) * self.fps)

    def grab(self, timeout_s: float = 1.0) -> Frame:
        deadline = time.monotonic() + timeout_s
        with self._lock:
            frames = self._frames
            if frames is None:
                raise CameraError("folder camera is not open")
            count = len(frames)
            failed_in_row = 0
            while True:
                wanted = self._next_index(deadline, count)
                image, label = frames.read(wanted % count)
                self._last = wanted
                if image is None:
                    self.failed += 1
                    failed_in_row += 1
                    log.warning("folder camera: cannot read %s; skipped", label)
                    if failed_in_row >= count:
                        raise CameraError(f"{self.source}: none of the frames can be read")
                    continue
                # Ids are positions in the endless recording; unreadable files are gaps too.
                skipped = wanted - self._last_delivered - 1
                self._last_delivered = wanted
                return Frame(
                    image=image,
                    frame_id=wanted,
                    timestamp_s=time.monotonic(),
                    skipped=skipped,
                    meta={"source": label, "index": wanted % count, "pass": wanted // count},
                )

    def _next_index(self, deadline: float, count: int) -> int:
        """Index of the frame to deliver, waiting for it to be due; raises at the end."""
        if not self.loop and self._last + 1 >= count:
            raise EndOfRecording(f"{self.source}: end of the recording ({count} frames)")
        if self.fps is None:
            return self._last + 1
        due_at = self._start + (self._last + 1) / self.fps
        wait = due_at - time.monotonic()
        if wait > 0:
            if wait > deadline - time.monotonic():
                self._closed.wait(max(0.0, deadline - time.monotonic()))
                self._raise_if_closed()
                raise TimeoutError(f"folder camera: next frame is due in {wait:.2f} s")
            if self._closed.wait(wait):
                self._raise_if_closed()
        self._raise_if_closed()
        newest = max(self._last + 1, self._due_index(time.monotonic()))
        return newest if self.loop else min(newest, count - 1)

    def _raise_if_closed(self) -> None:
        if self._closed.is_set():
            raise CameraError("folder camera closed while grabbing")

    def info(self) -> dict[str, Any]:
        frames = self._frames
        return {
            "name": self.name,
            "source": str(self.source),
            "frames": len(frames) if frames is not None else None,
            "fps": self.fps,
            "loop": self.loop,
            "failed": self.failed,
            "native_fps": getattr(frames, "native_fps", None),
        }


def create(config: CameraConfig, context: BackendContext) -> FolderCamera:
    """The ``folder`` camera backend (entry point ``sorter_gui.cameras``)."""
    if config.folder is None:
        raise CameraError("camera.folder: the folder backend needs a folder or video file")
    return FolderCamera(Path(config.folder), fps=config.fps, loop=context.loop)
