"""Fixtures for the DOBOT tests: an emulator on a fresh pty and a client connected to it.

Imported by the ``test_dobot_*`` modules and the arm contract suite (kept out of a shared
conftest so the camera tests in this folder stay independent).
"""

from __future__ import annotations

import contextlib
import os
import select
import threading
import tty
from collections.abc import Iterator

import pytest

from sorter_gui.hardware.dobot import DobotEmulator, DobotMagician

# the emulator's clock runs 50x faster: a 150 mm move takes ~35 ms of test time
TIME_SCALE = 0.02
REQUEST_TIMEOUT_S = 0.2


@pytest.fixture
def emulator() -> Iterator[DobotEmulator]:
    with DobotEmulator(time_scale=TIME_SCALE) as emu:
        yield emu


def make_client(emu: DobotEmulator, **options: object) -> DobotMagician:
    options.setdefault("time_scale", emu.time_scale)
    options.setdefault("request_timeout_s", REQUEST_TIMEOUT_S)
    return DobotMagician(emu.port, **options)  # type: ignore[arg-type]


@pytest.fixture
def dobot(emulator: DobotEmulator) -> Iterator[DobotMagician]:
    arm = make_client(emulator)
    arm.connect()
    yield arm
    arm.close()


def arm_settled(emu: DobotEmulator) -> bool:
    """Nothing moves and nothing more can start on the emulated arm: its queue is empty, stopped
    or held by an alarm (read first), and no motion runs (read after). Final once no client is
    left to send it anything, so no wait for "nothing else happens" is needed then."""
    held = emu.queue_length == 0 or not emu.running or bool(emu.alarms)
    return held and not emu.is_moving


class SilentPort:
    """A raw pty with nothing behind it, or a babbling one (``garbage`` bytes every 5 ms)."""

    def __init__(self, garbage: bytes = b"") -> None:
        self.master, self.slave = os.openpty()
        tty.setraw(self.master)
        tty.setraw(self.slave)
        self.path = os.ttyname(self.slave)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        if garbage:
            self._thread = threading.Thread(target=self._babble, args=(garbage,), daemon=True)
            self._thread.start()

    def _babble(self, garbage: bytes) -> None:
        while not self._stop.wait(0.005):
            try:
                os.write(self.master, garbage)
                if select.select([self.master], [], [], 0)[0]:
                    os.read(self.master, 4096)  # swallow what the client sends
            except OSError:
                return

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(2.0)
        for fd in (self.master, self.slave):
            with contextlib.suppress(OSError):
                os.close(fd)
