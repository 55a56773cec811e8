"""The ``dobot`` arm backend (entry point ``sorter_gui.arms``)."""

from __future__ import annotations

from sorter_gui.config import ArmConfig
from sorter_gui.hardware.backend import ArmBackend, BackendContext
from sorter_gui.hardware.dobot.client import DobotMagician


def create(config: ArmConfig, context: BackendContext) -> DobotMagician:
    return DobotMagician(
        config.port,  # None: found by its USB id
        limits=config.limits.build(),
        speed_mm_s=config.speed_mm_s,
        acceleration_mm_s2=config.acceleration_mm_s2,
        jump_height_mm=config.jump_height_mm,
    )


def list_serial_ports() -> list[str]:
    """Serial devices for the arm panel's port chooser."""
    from serial.tools import list_ports

    return sorted(info.device for info in list_ports.comports())


BACKEND = ArmBackend(create=create, reconnects=True, list_ports=list_serial_ports)
