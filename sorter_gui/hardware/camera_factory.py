"""One place that turns ``[camera]`` configuration into a Camera backend (no Qt)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from sorter_gui.config import CameraConfig
from sorter_gui.hardware.camera import Camera, CameraError


def make_camera(
    config: CameraConfig,
    *,
    basler_settings: Any = None,
    world: Any = None,
    loop: bool = True,
) -> Camera:
    """The backend ``config.backend`` names, not yet opened.

    ``basler_settings`` (a :class:`~sorter_gui.hardware.basler.BaslerSettings`) overrides
    ``config.basler_settings`` (a settings file), which overrides the values in ``config``.
    ``world`` is the shared simulated world for ``sim`` (a fresh demo world when None).
    """
    if config.backend == "basler":
        from sorter_gui.hardware.basler import BaslerCamera, BaslerSettings, load_settings

        settings = basler_settings
        if settings is None and config.basler_settings is not None:
            settings = load_settings(config.basler_settings)
        if settings is None:
            settings = BaslerSettings.from_camera_config(config)
        return BaslerCamera(settings, serial=config.serial)
    if config.backend == "folder":
        from sorter_gui.hardware.folder_camera import FolderCamera

        if config.folder is None:
            raise CameraError("camera.folder: the folder backend needs a folder or video file")
        return FolderCamera(Path(config.folder), fps=config.fps, loop=loop)
    if config.backend == "sim":
        return _make_sim_camera(config, world)
    raise CameraError(f"camera.backend: unknown backend {config.backend!r}")


def _make_sim_camera(config: CameraConfig, world: Any) -> Camera:
    try:
        from sorter_gui import sim
    except ImportError as exc:  # pragma: no cover - the sim package is part of the product
        raise CameraError(f"the simulated camera is not available: {exc}") from None
    sim_camera = getattr(sim, "SimCamera", None)
    if sim_camera is None:
        raise CameraError("the simulated camera (sorter_gui.sim.SimCamera) is not available")
    if world is None:
        world = sim.SimWorld(sim.make_scene(seed=0, parts=12))
    kwargs: dict[str, Any] = {"fps": config.fps}
    if config.width is not None:
        kwargs["width"] = config.width
    if config.height is not None:
        kwargs["height"] = config.height
    return sim_camera(world, **kwargs)
