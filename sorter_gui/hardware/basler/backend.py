"""The ``basler`` camera backend (entry point ``sorter_gui.cameras``)."""

from __future__ import annotations

from sorter_gui.config import CameraConfig
from sorter_gui.hardware.backend import BackendContext
from sorter_gui.hardware.basler.camera import BaslerCamera
from sorter_gui.hardware.basler.settings import BaslerSettings, load_settings


def create(config: CameraConfig, context: BackendContext) -> BaslerCamera:
    """``context.basler_settings`` overrides ``config.basler_settings`` (a settings file),
    which overrides the values in ``config``."""
    settings = context.basler_settings
    if settings is None and config.basler_settings is not None:
        settings = load_settings(config.basler_settings)
    if settings is None:
        settings = BaslerSettings.from_camera_config(config)
    return BaslerCamera(settings, serial=config.serial)
