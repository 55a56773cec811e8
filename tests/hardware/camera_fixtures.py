"""Helpers shared by the camera tests: rendered scenes, emulator set-up, pylon test doubles.

Imported by name from the camera test modules (pytest puts this folder on ``sys.path``).
"""

from __future__ import annotations

import os
import threading
from pathlib import Path
from typing import Any

import cv2
import numpy as np

# The emulator count is read at each EnumerateDevices(); set before any camera test runs.
os.environ["PYLON_CAMEMU"] = "2"

SCENE_SIZE = (320, 256)  # width, height: small, so the emulator and the demosaic are quick
# Flat colour fields survive a Bayer round trip exactly away from their edges.
PRIMARIES = {"blue": (255, 0, 0), "green": (0, 255, 0), "red": (0, 0, 255), "white": (255,) * 3}


def render_scene(index: int, size: tuple[int, int] = SCENE_SIZE) -> np.ndarray:
    """A synthetic table top: four colour fields (for the Bayer check) and ``index`` bright
    bars along the bottom (to tell the scenes apart after the Bayer round trip)."""
    width, height = size
    image = np.full((height, width, 3), 60, np.uint8)
    field_w = width // 4
    for k, colour in enumerate(PRIMARIES.values()):
        cv2.rectangle(image, (k * field_w + 8, 8), ((k + 1) * field_w - 8, height // 2), colour, -1)
    for bar in range(index + 1):
        x = 10 + bar * 30
        cv2.rectangle(image, (x, height - 60), (x + 18, height - 12), (200, 200, 200), -1)
    return image


def scene_index(image: np.ndarray) -> int:
    """Count the bars :func:`render_scene` drew (the scene's index)."""
    height = image.shape[0]
    row = image[height - 36, :, 1] > 130
    return max(0, int(np.count_nonzero(np.diff(row.astype(np.int8)) == 1)) - 1)


def field_colour(image: np.ndarray, k: int) -> np.ndarray:
    """Median BGR of the middle of colour field ``k``."""
    height, width = image.shape[:2]
    field_w = width // 4
    x0, x1 = k * field_w + 20, (k + 1) * field_w - 20
    patch = image[24 : height // 2 - 16, x0:x1].reshape(-1, 3)
    return np.median(patch, axis=0)


def write_scenes(folder: Path, count: int = 3) -> list[np.ndarray]:
    folder.mkdir(parents=True, exist_ok=True)
    images = [render_scene(i) for i in range(count)]
    for i, image in enumerate(images):
        cv2.imwrite(str(folder / f"scene_{i:02d}.png"), image)
    return images


class GrabInThread:
    """Runs ``camera.grab(timeout_s)`` in a thread and records what it returned or raised."""

    def __init__(self, camera: Any, timeout_s: float) -> None:
        self.result: Any = None
        self.error: BaseException | None = None
        self.started = threading.Event()
        self.thread = threading.Thread(target=self._run, args=(camera, timeout_s), daemon=True)

    def _run(self, camera: Any, timeout_s: float) -> None:
        self.started.set()
        try:
            self.result = camera.grab(timeout_s)
        except BaseException as exc:
            self.error = exc

    def start(self) -> GrabInThread:
        self.thread.start()
        self.started.wait(5)
        return self


# --- test doubles for what the pylon emulator cannot do ---------------------------------


class FakeNode:
    """A GenICam node as far as :mod:`sorter_gui.hardware.basler.features` uses one."""

    def __init__(
        self,
        value: Any,
        low: float = 0,
        high: float = 1e9,
        inc: int = 1,
        symbolics: tuple[str, ...] = (),
        writable: bool = True,
    ) -> None:
        self.value, self.low, self.high, self.inc = value, low, high, inc
        self.symbolics, self.writable = symbolics, writable
        self.writes: list[Any] = []

    def IsValid(self) -> bool:
        return True

    def IsReadable(self) -> bool:
        return True

    def IsWritable(self) -> bool:
        return self.writable

    def GetValue(self) -> Any:
        return self.value

    def SetValue(self, value: Any) -> None:
        if self.symbolics and value not in self.symbolics:
            raise ValueError(f"{value!r} not in {self.symbolics}")
        self.writes.append(value)
        self.value = value

    def GetMin(self) -> float:
        return self.low

    def GetMax(self) -> float:
        return self.high

    def GetInc(self) -> int:
        return self.inc

    def GetSymbolics(self) -> tuple[str, ...]:
        return self.symbolics


class FakeNodeMap:
    def __init__(self, nodes: dict[str, FakeNode]) -> None:
        self.nodes = nodes

    def GetNode(self, name: str) -> FakeNode | None:
        return self.nodes.get(name)


def pilot_nodemap() -> FakeNodeMap:
    """The older feature names of the paper's piA2400-17gc (no SFNC 2 names)."""
    return FakeNodeMap(
        {
            "PixelFormat": FakeNode(
                "Mono8", symbolics=("Mono8", "BayerBG8", "BayerBG12", "YUV422Packed")
            ),
            "Width": FakeNode(2448, 16, 2448, inc=2),
            "Height": FakeNode(2050, 16, 2050, inc=2),
            "WidthMax": FakeNode(2448),
            "HeightMax": FakeNode(2050),
            "OffsetX": FakeNode(0, 0, 2432, inc=2),
            "OffsetY": FakeNode(0, 0, 2034, inc=2),
            "ExposureAuto": FakeNode("Continuous", symbolics=("Off", "Once", "Continuous")),
            "ExposureTimeAbs": FakeNode(10000.0, 20.0, 1e6),
            "GainAuto": FakeNode("Off", symbolics=("Off", "Once", "Continuous")),
            "GainSelector": FakeNode("All", symbolics=("All",)),
            "GainRaw": FakeNode(300, 0, 500),
            "AcquisitionFrameRateEnable": FakeNode(False),
            "AcquisitionFrameRateAbs": FakeNode(10.0, 0.1, 17.1),
            "ResultingFrameRateAbs": FakeNode(17.1),
            "GevHeartbeatTimeout": FakeNode(3000, 500, 60000),
        }
    )


class InstantCameraProxy:
    """Wraps a real (emulated) InstantCamera, replacing the parts a test needs to fake."""

    def __init__(
        self,
        real: Any,
        *,
        open_error: BaseException | None = None,
        tl_nodemap: Any = None,
    ) -> None:
        self._real = real
        self._open_error = open_error
        self._tl_nodemap = tl_nodemap
        self.destroyed = False

    def Open(self) -> None:
        if self._open_error is not None:
            raise self._open_error
        self._real.Open()

    def GetTLNodeMap(self) -> Any:
        return self._tl_nodemap if self._tl_nodemap is not None else self._real.GetTLNodeMap()

    def DestroyDevice(self) -> None:
        self.destroyed = True
        self._real.DestroyDevice()

    def __getattr__(self, name: str) -> Any:
        return getattr(self._real, name)
