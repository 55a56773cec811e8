"""The camera interface every backend (simulated, Basler, image folder) implements."""

from __future__ import annotations

import abc
from dataclasses import dataclass, field
from types import TracebackType
from typing import Any

import numpy as np


class CameraError(RuntimeError):
    """A camera could not be opened, configured or read; the message says which and why."""


class CameraDisconnected(CameraError):
    """The camera vanished (unplugged, powered off, network gone)."""


@dataclass(frozen=True)
class Frame:
    """One image as it left the camera backend.

    ``image`` is (H, W, 3) BGR uint8, row-major. ``timestamp_s`` is ``time.monotonic()`` at
    delivery; ``skipped`` counts frames the camera produced but nobody consumed before this one.
    """

    image: np.ndarray
    frame_id: int
    timestamp_s: float
    skipped: int = 0
    meta: dict[str, Any] = field(default_factory=dict)

    @property
    def height(self) -> int:
        return int(self.image.shape[0])

    @property
    def width(self) -> int:
        return int(self.image.shape[1])


class Camera(abc.ABC):
    """A source of frames. Blocking and single-threaded: the cell layer owns the thread.

    Lifecycle: ``open()`` → any number of ``grab()`` → ``close()``. ``close()`` is idempotent
    and safe to call from another thread to wake a blocked ``grab()``.
    """

    name: str = "camera"

    @abc.abstractmethod
    def open(self) -> None: ...

    @abc.abstractmethod
    def close(self) -> None: ...

    @property
    @abc.abstractmethod
    def is_open(self) -> bool: ...

    @abc.abstractmethod
    def grab(self, timeout_s: float = 1.0) -> Frame:
        """Return the newest frame; raise ``TimeoutError`` when none came within the timeout,
        :class:`CameraDisconnected` when the device is gone, :class:`CameraError` otherwise."""

    def info(self) -> dict[str, Any]:
        """Settings as applied and read back from the device (for display and logs)."""
        return {"name": self.name}

    def __enter__(self) -> Camera:
        self.open()
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()
