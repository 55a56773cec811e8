"""A DOBOT Magician firmware stand-in on a pseudo-terminal.

The emulator opens a pty pair (both ends raw), serves the protocol on the master end and hands
out the slave path, which a client opens with ``serial.Serial(path)`` exactly like a real port.
What it answers is :class:`~sorter_gui.hardware.dobot.firmware.Firmware` (queue in simulated
time, index, pose, alarms, gripper, its own log of executed commands); this module adds the
wire: faults injected into replies (dropped, corrupted, stray bytes, delayed), requests lost on
the way in, a log of every frame received, and the faults of a real arm in a real cell: a link
that goes silent or talks garbage, a USB cable pulled (the arm keeps running its queue) and
plugged back in on a new path, alarms mid-motion, and the queue stopped and cleared by another
client (a second program, the arm's own controls).
"""

from __future__ import annotations

import contextlib
import logging
import os
import random
import select
import threading
import time
import tty
from dataclasses import dataclass
from types import TracebackType
from typing import Literal

from sorter_gui.domain.arm import ArmLimits, GripperState, Pose
from sorter_gui.hardware.dobot import protocol as p
from sorter_gui.hardware.dobot.firmware import DEFAULT_HOME, DEFAULT_LIMITS, Executed, Firmware
from sorter_gui.hardware.dobot.motion import MotionParams

log = logging.getLogger(__name__)

__all__ = ["DobotEmulator", "Executed", "Faults", "LinkFault"]

LinkFault = Literal["silent", "garbage"]


@dataclass
class Faults:
    """Probabilities (0..1) of faults applied to each reply, and fixed extras."""

    drop_reply: float = 0.0
    corrupt_reply: float = 0.0  # one byte of the reply flipped (bad checksum or broken header)
    stray_bytes: float = 0.0  # a few garbage bytes sent before the reply
    delay_s: float = 0.0  # added before every reply
    delay_jitter_s: float = 0.0  # plus uniform 0..jitter

    def __post_init__(self) -> None:
        for name in ("drop_reply", "corrupt_reply", "stray_bytes"):
            value = getattr(self, name)
            if not 0.0 <= value <= 1.0:
                raise ValueError(f"Faults.{name} must be a probability in [0, 1], got {value}")
        if self.delay_s < 0 or self.delay_jitter_s < 0:
            raise ValueError("Faults.delay_s and delay_jitter_s must be >= 0")


class DobotEmulator:
    """Serve the DOBOT protocol on a pty until :meth:`stop`.

    ``with DobotEmulator(time_scale=0.01) as emu: serial.Serial(emu.port)`` ...
    """

    def __init__(
        self,
        *,
        time_scale: float = 1.0,
        limits: ArmLimits = DEFAULT_LIMITS,
        faults: Faults | None = None,
        seed: int = 0,
        home: Pose = DEFAULT_HOME,
        queue_capacity: int = 32,
        home_silence_s: float = 1.5,
        device_name: str = "Dobot Magician (emulated)",
        serial_number: str = "EMU-0001",
        version: tuple[int, int, int] = (3, 7, 0),
        baudrate: int | None = None,
    ) -> None:
        if baudrate is not None and baudrate <= 0:
            raise ValueError(f"baudrate must be > 0, got {baudrate}")
        self.baudrate = baudrate  # when set, each reply waits for the wire time of 8N1 bytes
        self.firmware = Firmware(
            time_scale=time_scale,
            limits=limits,
            home=home,
            queue_capacity=queue_capacity,
            home_silence_s=home_silence_s,
            device_name=device_name,
            serial_number=serial_number,
            version=version,
        )
        self.time_scale = time_scale
        self.queue_capacity = queue_capacity
        self.faults = faults or Faults()
        self._rng = random.Random(seed)
        self._lock = threading.Lock()
        self._drop_next: list[int | None] = []  # forced reply drops (None: any command)
        self._lose_next: list[int | None] = []  # requests lost on the way in
        self._received: list[p.Frame] = []
        self._received_at: list[float] = []  # monotonic time each frame was parsed
        self._replies_sent = 0
        self._replies_dropped = 0
        self._master: int | None = None
        self._slave: int | None = None
        self._port = ""
        self._stopping = threading.Event()  # the whole emulator
        self._wire_down = threading.Event()  # the pty only (vanish)
        self._threads: list[threading.Thread] = []
        self._io_thread: threading.Thread | None = None
        self._write_lock = threading.Lock()
        self._link_fault: LinkFault | None = None
        self.external_stops = 0

    # --- lifecycle -----------------------------------------------------------------

    @property
    def port(self) -> str:
        """The slave device path a client opens (``/dev/pts/N``)."""
        if not self._port:
            raise RuntimeError("emulator not started")
        return self._port

    def start(self) -> str:
        self._stopping.clear()
        self._threads = [
            threading.Thread(
                target=self.firmware.run,
                args=(self._stopping,),
                name="dobot-emu-queue",
                daemon=True,
            ),
        ]
        self._threads[0].start()
        self._open_wire()
        log.info("DOBOT emulator serving on %s (time scale %g)", self._port, self.time_scale)
        return self._port

    def _open_wire(self) -> None:
        master, slave = os.openpty()
        tty.setraw(master)
        tty.setraw(slave)
        self._master, self._slave = master, slave
        self._port = os.ttyname(slave)
        self._wire_down.clear()
        self._io_thread = threading.Thread(target=self._serve, name="dobot-emu-io", daemon=True)
        self._io_thread.start()

    def _close_wire(self) -> None:
        self._wire_down.set()
        io, self._io_thread = self._io_thread, None
        if io is not None and io is not threading.current_thread():
            io.join(timeout=2.0)
        self._close_fds()

    def stop(self) -> None:
        self._stopping.set()
        self.firmware.wake()
        self._close_wire()
        for thread in self._threads:
            if thread is not threading.current_thread():
                thread.join(timeout=2.0)
        self._threads = []

    def vanish(self) -> None:
        """The USB cable pulled: both pty ends close and the device node goes, but the arm
        (the firmware) keeps running what it was sent. :meth:`reappear` plugs it back in."""
        log.info("DOBOT emulator on %s vanishes", self._port)
        self._close_wire()

    def reappear(self) -> str:
        """The cable plugged back in: a new pty (a new path, as a USB device may get), the
        same arm with its state and queue. Returns the new port."""
        if self._stopping.is_set():
            raise RuntimeError("emulator stopped")
        if self._master is not None:
            raise RuntimeError("emulator has not vanished")
        self._open_wire()
        log.info("DOBOT emulator reappears on %s", self._port)
        return self._port

    def set_link_fault(self, fault: LinkFault | None) -> None:
        """``"silent"``: requests are read but nothing is answered; ``"garbage"``: every reply
        is replaced by random bytes (a wrong baud rate, a failing cable); None: healthy."""
        with self._lock:
            self._link_fault = fault

    def stop_from_elsewhere(self, clear: bool = True) -> None:
        """Another client (a second program, the arm's own controls) force-stops the queue and,
        with ``clear``, drops everything in it; this emulator's client is not told."""
        with self._lock:
            self.external_stops += 1
        self.firmware.handle(p.queue_control(p.Cmd.QUEUE_FORCE_STOP))
        if clear:
            self.firmware.handle(p.queue_control(p.Cmd.QUEUE_CLEAR))

    def _close_fds(self) -> None:
        with self._write_lock:
            for fd in (self._master, self._slave):
                if fd is not None:
                    with contextlib.suppress(OSError):
                        os.close(fd)
            self._master = self._slave = None

    def __enter__(self) -> DobotEmulator:
        self.start()
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.stop()

    # --- observation (the firmware's state, and the wire's log) ------------------------

    @property
    def executed(self) -> list[Executed]:
        """The queued commands run so far, in execution order (a copy)."""
        return self.firmware.executed

    @property
    def pose(self) -> Pose:
        return self.firmware.pose

    @property
    def gripper(self) -> GripperState:
        return self.firmware.gripper

    @property
    def alarms(self) -> tuple[int, ...]:
        return self.firmware.alarms

    @property
    def current_index(self) -> int:
        return self.firmware.current_index

    @property
    def queue_length(self) -> int:
        return self.firmware.queue_length

    @property
    def max_queue_length(self) -> int:
        return self.firmware.max_queue_length

    @property
    def max_motions_pending(self) -> int:
        return self.firmware.max_motions_pending

    @property
    def running(self) -> bool:
        return self.firmware.running

    @property
    def is_moving(self) -> bool:
        return self.firmware.is_moving

    @property
    def motion_params(self) -> MotionParams:
        return self.firmware.motion_params

    def raise_alarm(self, code: int, *, stop_motion: bool = True) -> None:
        """Set an alarm as if the firmware had detected a fault: the queue pauses and, with
        ``stop_motion``, the running motion stops where it is (a lost step, a limit)."""
        self.firmware.raise_alarm(code, stop_motion=stop_motion)

    @property
    def received(self) -> list[p.Frame]:
        """Every valid frame the emulator received (a copy)."""
        with self._lock:
            return list(self._received)

    @property
    def received_at(self) -> list[float]:
        """When each frame of :attr:`received` was parsed (``time.monotonic()``)."""
        with self._lock:
            return list(self._received_at)

    @property
    def replies_dropped(self) -> int:
        with self._lock:
            return self._replies_dropped

    # --- fault injection ---------------------------------------------------------------

    def drop_next_reply(self, cmd: int | None = None, count: int = 1) -> None:
        """Drop the next ``count`` replies to command ``cmd`` (any command when None)."""
        with self._lock:
            self._drop_next.extend([cmd] * count)

    def lose_next_request(self, cmd: int | None = None, count: int = 1) -> None:
        """Lose the next ``count`` requests of command ``cmd`` on the way in (as if corrupted on
        the wire): not applied, not answered."""
        with self._lock:
            self._lose_next.extend([cmd] * count)

    # --- the wire ----------------------------------------------------------------------

    def _serve(self) -> None:
        parser = p.FrameParser()
        master = self._master
        assert master is not None
        while not (self._stopping.is_set() or self._wire_down.is_set()):
            quiet = self.firmware.is_quiet(time.monotonic())
            if quiet > 0:  # homing: the firmware reads nothing for a while
                self._stopping.wait(min(quiet, 0.05))
                continue
            try:
                ready, _, _ = select.select([master], [], [], 0.05)
                if not ready:
                    continue
                data = os.read(master, 4096)
            except OSError:
                return
            if not data:
                return
            for frame in parser.feed(data):
                if self._lost(frame):
                    continue
                reply = self.firmware.handle(frame)
                if reply is not None:
                    self._send_reply(frame, reply)

    def _lost(self, frame: p.Frame) -> bool:
        with self._lock:
            lost = _take(self._lose_next, frame.cmd)
            if not lost:
                self._received.append(frame)
                self._received_at.append(time.monotonic())
            return lost

    def _send_reply(self, request: p.Frame, reply: p.Frame) -> None:
        f = self.faults
        with self._lock:
            if self._link_fault == "silent":
                self._replies_dropped += 1
                return
            if self._link_fault == "garbage":
                junk = bytes(self._rng.randrange(256) for _ in range(self._rng.randint(4, 24)))
                self._write(junk.replace(b"\xaa", b"\x55"))  # never a frame header
                return
            drop = _take(self._drop_next, request.cmd) or self._rng.random() < f.drop_reply
            corrupt = self._rng.random() < f.corrupt_reply
            stray = self._rng.random() < f.stray_bytes
            delay = f.delay_s + (self._rng.random() * f.delay_jitter_s if f.delay_jitter_s else 0)
            if drop:
                self._replies_dropped += 1
                return
            data = bytearray(reply.encode())
            if corrupt:
                position = self._rng.randrange(len(data))
                data[position] ^= 1 << self._rng.randrange(8)
            if stray:
                data[:0] = bytes(self._rng.randrange(256) for _ in range(self._rng.randint(1, 6)))
            self._replies_sent += 1
        if self.baudrate:
            delay += (len(request.encode()) + len(data)) * 10 / self.baudrate
        if delay > 0:
            time.sleep(delay)
        self._write(bytes(data))

    def _write(self, data: bytes) -> None:
        with self._write_lock:
            if self._master is None:
                return
            with contextlib.suppress(OSError):
                os.write(self._master, data)


def _take(wanted: list[int | None], cmd: int) -> bool:
    """Remove and report the first entry of ``wanted`` matching ``cmd`` (None matches all)."""
    for i, c in enumerate(wanted):
        if c is None or c == cmd:
            del wanted[i]
            return True
    return False
