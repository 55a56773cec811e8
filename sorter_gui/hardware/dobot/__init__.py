"""DOBOT Magician over its serial protocol (no Qt): protocol, link, client and a pty emulator."""

from __future__ import annotations

from sorter_gui.hardware.dobot.client import DobotMagician
from sorter_gui.hardware.dobot.connection import DeviceInfo
from sorter_gui.hardware.dobot.emulator import DobotEmulator, Executed, Faults
from sorter_gui.hardware.dobot.link import NoReply, PortLost, SerialLink, find_dobot_ports

__all__ = [
    "DeviceInfo",
    "DobotEmulator",
    "DobotMagician",
    "Executed",
    "Faults",
    "NoReply",
    "PortLost",
    "SerialLink",
    "find_dobot_ports",
]
