"""The serial link to a DOBOT: the one owner of the port.

A request is one transaction under the I/O lock: drain stray input, write the frame, read the
stream until the reply with the same id and ctrl arrives or the per-request timeout passes.
Reads and immediate sets are retried; queued sets never are (the caller decides what a lost
queued ack means). A separate write lock, held only for the duration of one ``write`` call,
serialises frames on the wire, so :meth:`SerialLink.write_priority` (the e-stop path) never
waits behind a transaction that is waiting for its reply.

Every emergency stop bumps the link's ``generation``; a transaction started in an older
generation gives up at its next read (within one read slice, 10 ms) and a queued frame from an
older generation is never written — the check and the write happen under the same write lock
as the e-stop's own frame, so nothing queued before an e-stop can reach the arm after it. The
write lock is re-entrant: an exit guard's signal handler that interrupts this thread inside a
write can still write the e-stop (and then unwinds, so the interrupted write never happens).

One controller per arm: :meth:`SerialLink.open` takes the port's lock file
(:mod:`sorter_gui.hardware.port_lock`, naming this program and pid) and opens the port with
pyserial's ``exclusive=True``; a second program gets :class:`ArmInUse` and sends nothing.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable

import serial
from serial.tools import list_ports

from sorter_gui.domain.arm import ArmError, ArmInUse, ArmLinkError, ArmStopped
from sorter_gui.hardware.dobot import protocol as p
from sorter_gui.hardware.port_lock import PortLock

log = logging.getLogger(__name__)

READ_SLICE_S = 0.01
PRIORITY_LOCK_S = 0.5  # a write is bounded by write_timeout, a read by one slice


class NoReply(ArmLinkError):
    """No valid reply within the request timeout (after the allowed retries)."""


class PortLost(ArmLinkError):
    """The serial port failed or went away."""


def find_dobot_ports() -> list[str]:
    """Serial ports whose USB VID/PID is one of the bridges DOBOT Magicians use."""
    found = []
    for info in list_ports.comports():
        for vid, pid in p.USB_IDS:
            if info.vid == vid and (pid is None or info.pid == pid):
                found.append(info.device)
                break
    return sorted(found)


def auto_detect_port() -> str:
    ports = find_dobot_ports()
    wanted = ", ".join(f"{v:04X}:{'any' if d is None else f'{d:04X}'}" for v, d in p.USB_IDS)
    if not ports:
        raise ArmError(
            f"no DOBOT found: no serial port with a USB VID:PID of {wanted}; "
            "is the arm plugged in and powered? (or give the port explicitly)"
        )
    if len(ports) > 1:
        raise ArmError(
            f"several possible DOBOT ports ({', '.join(ports)}); give the port explicitly"
        )
    return ports[0]


class SerialLink:
    """Framed request/reply over one serial port, safe to use from several threads."""

    def __init__(
        self,
        port: str,
        *,
        baudrate: int = p.BAUDRATE,
        timeout_s: float = 0.3,
        retries: int = 2,
        serial_factory: Callable[..., serial.Serial] = serial.Serial,
        program: str | None = None,
        exclusive: bool = True,
    ) -> None:
        if timeout_s <= 0:
            raise ValueError(f"request timeout must be > 0 s, got {timeout_s}")
        self.port = port
        self.baudrate = baudrate
        self.timeout_s = timeout_s
        self.retries = retries
        self._factory = serial_factory
        self._serial: serial.Serial | None = None
        self._lock = PortLock(port, program) if exclusive else None
        self._exclusive = exclusive
        self._io_lock = threading.Lock()
        self._write_lock = threading.RLock()
        self._parser = p.FrameParser()
        self._generation = 0
        self._generation_lock = threading.Lock()
        self.bytes_received = 0
        self.requests = 0
        self.timeouts = 0
        self.stray_frames = 0

    # --- lifecycle -------------------------------------------------------------------

    def open(self) -> None:
        """Take the port's lock, then open it exclusively (:class:`ArmInUse` when another
        program holds it; nothing is written then)."""
        if self._lock is not None:
            self._lock.acquire()
        try:
            self._serial = self._factory(
                self.port,
                self.baudrate,
                bytesize=serial.EIGHTBITS,
                parity=serial.PARITY_NONE,
                stopbits=serial.STOPBITS_ONE,
                timeout=READ_SLICE_S,
                write_timeout=1.0,
                xonxoff=False,
                rtscts=False,
                exclusive=self._exclusive,
            )
            self._serial.reset_input_buffer()
            self._serial.reset_output_buffer()
        except (serial.SerialException, OSError, ValueError) as exc:
            self._serial = None
            if self._lock is not None:
                self._lock.release()
            if "exclusively lock" in str(exc):  # pyserial's flock on the device itself
                raise ArmInUse(self.port, "another program", None) from None
            raise ArmLinkError(f"cannot open the arm port {self.port}: {exc}") from None
        self._parser.reset()

    def close(self) -> None:
        ser, self._serial = self._serial, None
        if ser is not None:
            try:
                ser.close()
            except (serial.SerialException, OSError) as exc:  # already gone
                log.debug("closing %s: %s", self.port, exc)
        if self._lock is not None:
            self._lock.release()

    @property
    def is_open(self) -> bool:
        return self._serial is not None

    @property
    def garbage_bytes(self) -> int:
        return self._parser.discarded

    @property
    def generation(self) -> int:
        return self._generation

    def new_generation(self) -> int:
        with self._generation_lock:
            self._generation += 1
            return self._generation

    # --- requests --------------------------------------------------------------------

    def request(
        self,
        frame: p.Frame,
        *,
        timeout_s: float | None = None,
        retries: int | None = None,
        generation: int | None = None,
        accept: Callable[[p.Frame], bool] | None = None,
    ) -> p.Frame:
        """Send ``frame`` and return its reply (same id and ctrl, and ``accept``-ed).

        ``generation``: the e-stop generation the caller started in (default: now); the request
        raises :class:`ArmStopped` if an e-stop happens first. ``None`` is not "ignore" — use
        :meth:`priority_request` for the e-stop's own requests.
        """
        gen = self._generation if generation is None else generation
        return self._request(frame, timeout_s, retries, gen, accept)

    def priority_request(self, frame: p.Frame, *, timeout_s: float | None = None) -> p.Frame:
        """A request that no e-stop interrupts (the e-stop sequence itself). It takes the I/O
        slot with a short timeout: a transaction in flight gives up within one read slice."""
        return self._request(frame, timeout_s, None, None, None, lock_timeout_s=PRIORITY_LOCK_S)

    def _request(
        self,
        frame: p.Frame,
        timeout_s: float | None,
        retries: int | None,
        generation: int | None,
        accept: Callable[[p.Frame], bool] | None,
        lock_timeout_s: float | None = None,
    ) -> p.Frame:
        timeout = self.timeout_s if timeout_s is None else timeout_s
        attempts = 1 if frame.is_queued else 1 + (self.retries if retries is None else retries)
        for attempt in range(attempts):
            wait = timeout * attempts + 5.0 if lock_timeout_s is None else lock_timeout_s
            if not self._io_lock.acquire(timeout=wait):
                raise ArmError(f"the arm port {self.port} is busy (no transaction slot)")
            try:
                reply = self._transact(frame, timeout, generation, accept)
            finally:
                self._io_lock.release()
            if reply is not None:
                return reply
            self.timeouts += 1
            log.debug("no reply to %s (attempt %d/%d)", frame, attempt + 1, attempts)
        raise NoReply(
            f"no reply from the arm on {self.port} to {_name(frame)} "
            f"within {timeout:.2f} s ({attempts} attempt{'s' if attempts > 1 else ''})"
        )

    def _transact(
        self,
        frame: p.Frame,
        timeout: float,
        generation: int | None,
        accept: Callable[[p.Frame], bool] | None,
    ) -> p.Frame | None:
        ser = self._port_or_raise()
        self.requests += 1
        try:
            self._discard_stray(ser)
            self._write(ser, frame.encode(), generation)
            deadline = time.monotonic() + timeout
            while True:
                if generation is not None and generation != self._generation:
                    raise ArmStopped(f"{_name(frame)} interrupted by an emergency stop")
                chunk = ser.read(ser.in_waiting or 1)
                if chunk:
                    self.bytes_received += len(chunk)
                    for reply in self._parser.feed(chunk):
                        if reply.key == frame.key and (accept is None or accept(reply)):
                            return reply
                        self.stray_frames += 1
                        log.debug("stray frame %s while waiting for %s", reply, _name(frame))
                if time.monotonic() >= deadline:
                    return None
        except (serial.SerialException, OSError) as exc:
            self.close()
            raise PortLost(f"lost the arm port {self.port}: {exc}") from None

    def _discard_stray(self, ser: serial.Serial) -> None:
        waiting = ser.in_waiting
        if waiting:
            data = ser.read(waiting)
            self.bytes_received += len(data)
            for stale in self._parser.feed(data):
                self.stray_frames += 1
                log.debug("late or stray frame %s discarded", stale)
        # whatever is still held is the start of an old reply or a corrupted length byte
        dropped = self._parser.discard_partial()
        if dropped:
            log.debug("%d bytes of an incomplete frame discarded", dropped)

    def _write(self, ser: serial.Serial, data: bytes, generation: int | None) -> None:
        with self._write_lock:
            # checked under the write lock: an e-stop frame and a stale frame cannot cross
            if generation is not None and generation != self._generation:
                raise ArmStopped("command dropped: an emergency stop happened first")
            ser.write(data)

    def write_priority(self, data: bytes, *, bump_generation: bool = True) -> float:
        """Write ``data`` at once, bypassing any transaction in flight; returns the monotonic
        time just after the bytes were handed to the port."""
        ser = self._port_or_raise()
        if not self._write_lock.acquire(timeout=1.0):
            raise ArmError(f"cannot write to the arm port {self.port}: a write is stuck")
        try:
            if bump_generation:
                self.new_generation()
            ser.write(data)
            return time.monotonic()
        except (serial.SerialException, OSError) as exc:
            raise PortLost(f"lost the arm port {self.port}: {exc}") from None
        finally:
            self._write_lock.release()

    def _port_or_raise(self) -> serial.Serial:
        ser = self._serial
        if ser is None:
            raise PortLost(f"the arm port {self.port} is not open")
        return ser


def estop_from_outside(port: str, frames: bytes) -> str | None:
    """Write e-stop ``frames`` to an arm another program holds: the port is opened without the
    lock and without exclusivity (the one thing a second program may do), written, closed.
    Returns the holder's description, or None when nobody held it."""
    lock = PortLock(port)
    holder: str | None = None
    try:
        lock.acquire()
    except ArmInUse as exc:
        holder = f"{exc.program} (pid {exc.pid})" if exc.pid is not None else exc.program
    try:
        ser = serial.Serial(port, p.BAUDRATE, timeout=READ_SLICE_S, write_timeout=1.0)
    except (serial.SerialException, OSError, ValueError) as exc:
        lock.release()
        raise ArmLinkError(f"cannot open the arm port {port}: {exc}") from None
    try:
        ser.write(frames)
        ser.flush()
    except (serial.SerialException, OSError) as exc:
        raise ArmLinkError(f"lost the arm port {port}: {exc}") from None
    finally:
        ser.close()
        lock.release()
    return holder


def _name(frame: p.Frame) -> str:
    try:
        name = p.Cmd(frame.cmd).name
    except ValueError:
        name = f"command {frame.cmd}"
    kinds = {int(p.Ctrl.GET): "get", int(p.Ctrl.SET): "set", int(p.Ctrl.QUEUED): "queued set"}
    kind = kinds.get(frame.ctrl, f"ctrl 0x{frame.ctrl:02X}")
    return f"{name} ({kind})"
