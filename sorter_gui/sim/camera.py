"""``SimCamera``: the :class:`Camera` that renders the shared simulated table."""

from __future__ import annotations

import logging
import math
import threading
import time
from typing import Any

import numpy as np

from sorter_gui.calibration.lens import LensModel
from sorter_gui.calibration.mapping import PlanarMapping
from sorter_gui.hardware.camera import Camera, CameraError, Frame
from sorter_gui.sim.geometry import CameraGeometry
from sorter_gui.sim.scene_render import TOOL_MARKER_RADIUS_MM, WorldRenderer
from sorter_gui.sim.synth import PartAnnotation
from sorter_gui.sim.world import SimWorld

log = logging.getLogger(__name__)


class SimCamera(Camera):
    """A camera over the simulated table. Frames come at ``fps`` on the camera's own clock
    (``fps=None``: as fast as they are asked for); ``grab`` returns the newest frame and counts
    the ones nobody took in ``Frame.skipped``."""

    name = "sim-camera"

    def __init__(
        self,
        world: SimWorld,
        width: int = 1280,
        height: int = 1024,
        fps: float | None = 17.0,
        *,
        background: str = "mat",
        noise_sigma: float = 1.5,
        seed: int = 0,
    ) -> None:
        if fps is not None and not (math.isfinite(fps) and fps > 0):
            raise ValueError(f"SimCamera: fps must be a positive number or None, got {fps!r}")
        self.world = world
        self.geometry: CameraGeometry = world.mount.geometry(width, height)
        self.width, self.height = self.geometry.width, self.geometry.height
        self.fps = fps
        self._background = background
        self._noise_sigma = noise_sigma
        self._seed = seed
        self._renderer: WorldRenderer | None = None
        self._render_lock = threading.Lock()
        self._closed = threading.Event()
        self._closed.set()
        self._t0 = 0.0
        self._last_id = -1

    # --- Camera -----------------------------------------------------------------------
    def open(self) -> None:
        self.renderer()  # build the background now, not on the first grab
        self._t0 = time.monotonic()
        self._last_id = -1
        self._closed.clear()
        log.info("simulated camera open: %dx%d at %s fps", self.width, self.height, self.fps)

    def close(self) -> None:
        self._closed.set()

    @property
    def is_open(self) -> bool:
        return not self._closed.is_set()

    def grab(self, timeout_s: float = 1.0) -> Frame:
        if self._closed.is_set():
            raise CameraError("simulated camera is not open (call open() first)")
        next_id = self._last_id + 1
        if self.fps is not None:
            due = self._t0 + next_id / self.fps
            wait = due - time.monotonic()
            if wait > timeout_s:
                if self._closed.wait(max(timeout_s, 0.0)):
                    raise CameraError("simulated camera was closed while waiting for a frame")
                raise TimeoutError(
                    f"no frame within {timeout_s:g} s (camera runs at {self.fps:g} fps)"
                )
            if wait > 0 and self._closed.wait(wait):
                raise CameraError("simulated camera was closed while waiting for a frame")
            frame_id = max(next_id, int((time.monotonic() - self._t0) * self.fps))
        else:
            frame_id = next_id
        skipped = frame_id - self._last_id - 1
        self._last_id = frame_id
        snap = self.world.snapshot()
        image = self.render(snap, frame_id)
        return Frame(
            image,
            frame_id,
            time.monotonic(),
            skipped,
            {"world_version": snap.version, "tool": snap.tool, "simulated": True},
        )

    def info(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "width": self.width,
            "height": self.height,
            "fps": self.fps,
            "scale_px_per_mm": round(self.geometry.scale_px_per_mm, 4),
            "distortion": self.geometry.mount.has_distortion,
        }

    # --- simulation extras ----------------------------------------------------------
    def renderer(self) -> WorldRenderer:
        with self._render_lock:
            look = self.world.look
            if self._renderer is None or self._renderer.look is not look:
                self._renderer = WorldRenderer(
                    self.geometry,
                    background=self._background,
                    seed=self._seed,
                    noise_sigma=self._noise_sigma,
                    bins=self.world.bins,
                    bin_radius_mm=self.world.bin_radius_mm,
                    look=look,
                    fiducials_mm=self.world.fiducials_mm,
                    fiducial_radius_mm=self.world.fiducial_radius_mm,
                )
            return self._renderer

    def render(self, snapshot: Any = None, frame_index: int = 0) -> np.ndarray:
        """Render the world (or a given snapshot) now, without the frame clock."""
        snap = snapshot if snapshot is not None else self.world.snapshot()
        renderer = self.renderer()
        with self._render_lock:
            return renderer.render(snap, frame_index)

    def annotations(self) -> list[PartAnnotation]:
        """Ground-truth labels of the catalogue's parts on the table (never a stranger), in this
        camera's pixels."""
        renderer = self.renderer()
        with self._render_lock:
            parts = tuple(p for p in self.world.parts if not self.world.is_stranger(p))
            return renderer.annotations(parts)

    def tool_marker_radius_px(self) -> float:
        """How large the table's tool marker (calibration) shows in this camera's frames."""
        return TOOL_MARKER_RADIUS_MM * self.geometry.scale_px_per_mm

    def mapping(self) -> PlanarMapping:
        """The exact pixel → table mapping of this camera at its resolution, with the world's
        gripper mounting offset and, with lens distortion on, the lens model."""
        lens = None
        if self.geometry.mount.has_distortion:
            lens = LensModel(
                self.geometry.camera_matrix,
                self.geometry.dist_coeffs,
                (self.width, self.height),
            )
        return PlanarMapping(
            self.geometry.pixel_to_table_h, self.world.gripper_offset_deg, lens=lens
        )
