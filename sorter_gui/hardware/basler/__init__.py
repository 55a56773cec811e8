"""The Basler camera backend (pypylon); see :class:`BaslerCamera`."""

from sorter_gui.hardware.basler.camera import BaslerCamera, CameraStats
from sorter_gui.hardware.basler.devices import DeviceSummary, list_devices
from sorter_gui.hardware.basler.settings import BaslerSettings, load_settings, save_settings

__all__ = [
    "BaslerCamera",
    "BaslerSettings",
    "CameraStats",
    "DeviceSummary",
    "list_devices",
    "load_settings",
    "save_settings",
]
