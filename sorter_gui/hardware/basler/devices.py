"""Finding Basler cameras and turning pylon's open errors into messages an operator can act on."""

from __future__ import annotations

import logging
import os
from dataclasses import asdict, dataclass
from typing import Any

from pypylon import genicam, pylon

from sorter_gui.hardware.camera import CameraError

log = logging.getLogger(__name__)

EMULATION_CLASS = "BaslerCamEmu"
# Phrases pylon and the GigE transport layer use when another process holds the camera.
_IN_USE_PHRASES = (
    "controlled by another application",
    "exclusively opened",
    "exclusive access",
    "access denied",
    "already opened",
    "in use",
)


@dataclass(frozen=True)
class DeviceSummary:
    serial: str
    model: str
    device_class: str
    friendly_name: str
    user_name: str = ""
    address: str = ""

    @property
    def emulated(self) -> bool:
        return self.device_class == EMULATION_CLASS

    def as_dict(self) -> dict[str, Any]:
        return {**asdict(self), "emulated": self.emulated}


def _summary(info: Any) -> DeviceSummary:
    def get(name: str) -> str:
        available = getattr(info, f"Is{name}Available", None)
        try:
            if available is not None and not available():
                return ""
            return str(getattr(info, f"Get{name}")())
        except Exception:
            return ""

    return DeviceSummary(
        serial=get("SerialNumber"),
        model=get("ModelName"),
        device_class=get("DeviceClass"),
        friendly_name=get("FriendlyName"),
        user_name=get("UserDefinedName"),
        address=get("IpAddress"),
    )


def list_devices() -> list[DeviceSummary]:
    """Every Basler camera pylon can see (emulated ones too while ``PYLON_CAMEMU`` is set)."""
    try:
        infos = pylon.TlFactory.GetInstance().EnumerateDevices()
    except genicam.GenericException as exc:
        raise CameraError(f"cannot list Basler cameras: {exc}") from None
    return [_summary(info) for info in infos]


def _no_device_message(serial: str | None) -> str:
    found = ", ".join(d.serial for d in list_devices()) or "none"
    if serial is None:
        hint = "" if os.environ.get("PYLON_CAMEMU") else " (set PYLON_CAMEMU=1 for an emulated one)"
        return f"no Basler camera found{hint}"
    return f"no Basler camera with serial number {serial!r} (cameras found: {found})"


def create_device(serial: str | None) -> Any:
    """A pylon device for the camera with ``serial``, or the first one found when None."""
    factory = pylon.TlFactory.GetInstance()
    try:
        if serial is None:
            return factory.CreateFirstDevice()
        info = pylon.DeviceInfo()
        info.SetSerialNumber(serial)
        return factory.CreateFirstDevice(info)
    except genicam.GenericException as exc:
        if "no device is available" in str(exc).lower():
            raise CameraError(_no_device_message(serial)) from None
        raise CameraError(f"cannot create Basler camera {serial or '(first)'}: {exc}") from None


def create_instant_camera(serial: str | None) -> Any:
    """The default factory :class:`BaslerCamera` uses: a fresh ``InstantCamera``."""
    return pylon.InstantCamera(create_device(serial))


def is_in_use_error(exc: BaseException) -> bool:
    text = str(exc).lower()
    return any(phrase in text for phrase in _IN_USE_PHRASES)


def open_error(exc: BaseException, serial: str | None) -> CameraError:
    """The :class:`CameraError` for a failed ``InstantCamera.Open()``."""
    who = f"Basler camera {serial}" if serial else "the Basler camera"
    if is_in_use_error(exc):
        return CameraError(
            f"{who} is in use by another program (pylon Viewer or a second sorter-gui?); "
            f"close that program and try again [pylon: {str(exc).strip()}]"
        )
    return CameraError(f"cannot open {who}: {str(exc).strip()}")
