"""One place that turns ``[camera]`` configuration into a Camera backend (no Qt)."""

from __future__ import annotations

from typing import Any

from sorter_gui.config import CameraConfig
from sorter_gui.hardware.backend import BackendContext, camera_backend
from sorter_gui.hardware.camera import Camera


def make_camera(
    config: CameraConfig,
    *,
    basler_settings: Any = None,
    context: BackendContext | None = None,
    loop: bool = True,
) -> Camera:
    """The backend ``config.backend`` names, not yet opened.

    ``basler_settings`` (a :class:`~sorter_gui.hardware.basler.BaslerSettings`) overrides
    ``config.basler_settings`` (a settings file), which overrides the values in ``config``.
    ``context``: what the cell passes (the simulated table); a camera on its own without it.
    """
    context = context or BackendContext()
    context = BackendContext(
        app=context.app,
        table=context.table,
        on_pose=context.on_pose,
        loop=loop,
        basler_settings=basler_settings,
    )
    return camera_backend(config.backend).create(config, context)
