"""DOBOT Magician serial protocol: frames, checksum, command ids and parameter layouts.

A frame is ``AA AA | len | id | ctrl | params | checksum`` where ``len`` counts id, ctrl and
params, and the checksum makes the byte sum of id, ctrl and params zero modulo 256. All numbers
are little-endian with explicit sizes. Nothing here does I/O; the client and the emulator both
build on it.
"""

from __future__ import annotations

import enum
import struct
from collections.abc import Iterable, Iterator
from dataclasses import dataclass

HEADER = b"\xaa\xaa"
MIN_LEN = 2
MAX_LEN = 0xA9
BAUDRATE = 115200

# USB-serial bridges seen on DOBOT Magicians: (vendor id, product id or None for any).
USB_IDS: tuple[tuple[int, int | None], ...] = (
    (0x10C4, None),  # Silicon Labs CP210x
    (0x1A86, 0x7523),  # WCH CH340
    (0x1A86, 0x55D4),  # QinHeng CH9102
)


class ProtocolError(ValueError):
    """Bytes that are not a valid frame or parameters of the wrong size."""


class Cmd(enum.IntEnum):
    DEVICE_SN = 0
    DEVICE_NAME = 1
    DEVICE_VERSION = 2
    POSE = 10
    ALARMS = 20  # ctrl 0x00 reads the bitmask, ctrl 0x01 clears all (the firmware's behaviour)
    HOME_PARAMS = 30
    HOME_CMD = 31
    END_EFFECTOR_PARAMS = 60
    SUCTION_CUP = 62
    GRIPPER = 63
    PTP_JOINT_PARAMS = 80
    PTP_COORDINATE_PARAMS = 81
    PTP_JUMP_PARAMS = 82
    PTP_COMMON_PARAMS = 83
    PTP_CMD = 84
    WAIT_CMD = 110
    QUEUE_START = 240
    QUEUE_STOP = 241
    QUEUE_FORCE_STOP = 242
    QUEUE_CLEAR = 245
    QUEUE_CURRENT_INDEX = 246
    QUEUE_LEFT_SPACE = 247


class Ctrl(enum.IntEnum):
    GET = 0x00
    SET = 0x01  # immediate set
    QUEUED = 0x03  # queued set; the reply carries the u64 queued-command index


class PtpMode(enum.IntEnum):
    JUMP_XYZ = 0
    MOVJ_XYZ = 1
    MOVL_XYZ = 2
    JUMP_ANGLE = 3
    MOVJ_ANGLE = 4
    MOVL_ANGLE = 5
    MOVJ_INC = 6
    MOVL_INC = 7
    MOVJ_XYZ_INC = 8
    JUMP_MOVL_XYZ = 9


CARTESIAN_MODES = frozenset(
    {PtpMode.JUMP_XYZ, PtpMode.MOVJ_XYZ, PtpMode.MOVL_XYZ, PtpMode.JUMP_MOVL_XYZ}
)

ALARM_NAMES: dict[int, str] = {
    0x00: "public: reset",
    0x01: "public: undefined instruction",
    0x02: "public: file system error",
    0x03: "public: MCU/FPGA communication failure",
    0x04: "public: angle sensor error",
    0x10: "planning: inverse kinematics singular",
    0x11: "planning: inverse kinematics out of range (unreachable target)",
    0x12: "planning: inverse kinematics limit",
    0x13: "planning: repeated data points",
    0x14: "planning: arc input parameter error",
    0x15: "planning: jump parameter error",
    0x20: "motion: kinematic singularity",
    0x21: "motion: inverse kinematics out of range",
    0x22: "motion: inverse kinematics limit",
    0x30: "overspeed: joint 1",
    0x31: "overspeed: joint 2",
    0x32: "overspeed: joint 3",
    0x33: "overspeed: joint 4",
    **{
        0x40 + i: f"limit: joint {i // 2 + 1} {'positive' if i % 2 == 0 else 'negative'}"
        for i in range(8)
    },
    0x48: "limit: joint 2/3 coupled lower",
    0x49: "limit: joint 2/3 coupled upper",
    0x50: "lost step: joint 1",
    0x51: "lost step: joint 2",
    0x52: "lost step: joint 3",
    0x53: "lost step: joint 4",
}
ALARM_BYTES = 16


def alarm_name(code: int) -> str:
    return ALARM_NAMES.get(code, "unknown alarm")


def describe_alarms(codes: Iterable[int]) -> str:
    return ", ".join(f"0x{c:02X} ({alarm_name(c)})" for c in codes) or "none"


# --- frames -------------------------------------------------------------------------


def checksum(payload: bytes) -> int:
    """The byte that makes ``sum(payload) + checksum`` zero modulo 256."""
    return (-sum(payload)) & 0xFF


@dataclass(frozen=True)
class Frame:
    cmd: int
    ctrl: int
    params: bytes = b""

    @property
    def key(self) -> tuple[int, int]:
        """What a reply is matched by: command id and ctrl."""
        return (self.cmd, self.ctrl)

    @property
    def is_queued(self) -> bool:
        return bool(self.ctrl & 0x02)

    def encode(self) -> bytes:
        return encode_frame(self.cmd, self.ctrl, self.params)

    def __str__(self) -> str:
        try:
            name = Cmd(self.cmd).name
        except ValueError:
            name = f"cmd{self.cmd}"
        return f"{name}/ctrl=0x{self.ctrl:02X}/{self.params.hex(' ') or '-'}"


def encode_frame(cmd: int, ctrl: int, params: bytes = b"") -> bytes:
    if not 0 <= cmd <= 0xFF or not 0 <= ctrl <= 0xFF:
        raise ProtocolError(f"command id {cmd} and ctrl {ctrl} must be bytes (0..255)")
    length = 2 + len(params)
    if length > MAX_LEN:
        raise ProtocolError(f"params of {len(params)} bytes exceed the frame limit of {MAX_LEN}")
    payload = bytes((cmd, ctrl)) + params
    return HEADER + bytes((length,)) + payload + bytes((checksum(payload),))


def decode_frame(data: bytes) -> Frame:
    """Decode exactly one complete frame, raising :class:`ProtocolError` on anything else."""
    if len(data) < 6 or data[:2] != HEADER:
        raise ProtocolError(f"not a frame (expected AA AA header, got {data[:6].hex(' ')})")
    length = data[2]
    if not MIN_LEN <= length <= MAX_LEN:
        raise ProtocolError(f"frame length byte {length} outside {MIN_LEN}..{MAX_LEN}")
    if len(data) != 3 + length + 1:
        raise ProtocolError(f"frame of {len(data)} bytes, its length byte says {length + 4}")
    payload = data[3 : 3 + length]
    if (sum(payload) + data[-1]) & 0xFF:
        raise ProtocolError(f"bad checksum 0x{data[-1]:02X} (expected 0x{checksum(payload):02X})")
    return Frame(payload[0], payload[1], bytes(payload[2:]))


class FrameParser:
    """Streaming frame parser: feed it bytes as they arrive, take complete frames out.

    Garbage between frames, impossible lengths and bad checksums are skipped by dropping one
    byte and scanning for the next ``AA AA``; ``discarded`` counts the bytes thrown away.
    """

    def __init__(self) -> None:
        self._buffer = bytearray()
        self.discarded = 0
        self.bad_checksums = 0
        self.frames = 0

    def feed(self, data: bytes) -> list[Frame]:
        self._buffer.extend(data)
        return list(self._drain())

    def pending(self) -> int:
        return len(self._buffer)

    def reset(self) -> None:
        self._buffer.clear()

    def discard_partial(self) -> int:
        """Throw away an incomplete frame held back (e.g. one whose length byte was corrupted
        and that would otherwise swallow the frames after it); returns the bytes dropped."""
        count = len(self._buffer)
        self._drop(count)
        return count

    def _drop(self, count: int) -> None:
        del self._buffer[:count]
        self.discarded += count

    def _complete_frame_after(self, offset: int) -> int | None:
        buf = self._buffer
        position = buf.find(HEADER, offset)
        while position >= 0:
            if position + 3 <= len(buf):
                length = buf[position + 2]
                end = position + 3 + length + 1
                complete = MIN_LEN <= length <= MAX_LEN and end <= len(buf)
                if complete and (sum(buf[position + 3 : end - 1]) + buf[end - 1]) & 0xFF == 0:
                    return position
            position = buf.find(HEADER, position + 1)
        return None

    def _drain(self) -> Iterator[Frame]:
        buf = self._buffer
        while True:
            start = buf.find(HEADER)
            if start < 0:
                # keep a trailing AA: it may be the first half of the next header
                keep = 1 if buf[-1:] == b"\xaa" else 0
                self._drop(len(buf) - keep)
                return
            if start:
                self._drop(start)
            if len(buf) < 3:
                return
            length = buf[2]
            if not MIN_LEN <= length <= MAX_LEN:
                self._drop(1)
                continue
            end = 3 + length + 1
            if len(buf) < end:
                # incomplete: but if a complete valid frame already follows inside the bytes this
                # one claims, its length byte was corrupted; skip to that frame
                later = self._complete_frame_after(1)
                if later is None:
                    return
                self._drop(later)
                continue
            payload = bytes(buf[3 : 3 + length])
            if (sum(payload) + buf[end - 1]) & 0xFF:
                self.bad_checksums += 1
                self._drop(1)
                continue
            del buf[:end]
            self.frames += 1
            yield Frame(payload[0], payload[1], payload[2:])


# --- parameter layouts ----------------------------------------------------------------


def _unpack(fmt: str, params: bytes, what: str) -> tuple:
    size = struct.calcsize(fmt)
    if len(params) < size:
        raise ProtocolError(f"{what}: expected {size} parameter bytes, got {len(params)}")
    return struct.unpack_from(fmt, params)


def pack_floats(*values: float) -> bytes:
    return struct.pack(f"<{len(values)}f", *values)


def unpack_floats(params: bytes, count: int, what: str) -> tuple[float, ...]:
    return _unpack(f"<{count}f", params, what)


def pack_u8(*values: int) -> bytes:
    return bytes(values)


def pack_u32(value: int) -> bytes:
    return struct.pack("<I", value)


def unpack_u32(params: bytes, what: str = "u32") -> int:
    return _unpack("<I", params, what)[0]


def pack_u64(value: int) -> bytes:
    return struct.pack("<Q", value)


def unpack_u64(params: bytes, what: str = "queued-command index") -> int:
    return _unpack("<Q", params, what)[0]


def pack_string(text: str) -> bytes:
    return text.encode("ascii") + b"\x00"


def unpack_string(params: bytes) -> str:
    return params.split(b"\x00", 1)[0].decode("ascii", errors="replace")


def pack_ptp(mode: int, x: float, y: float, z: float, r: float) -> bytes:
    return struct.pack("<B4f", mode, x, y, z, r)


def unpack_ptp(params: bytes) -> tuple[int, float, float, float, float]:
    return _unpack("<B4f", params, "SetPTPCmd")


@dataclass(frozen=True)
class PoseReply:
    x: float
    y: float
    z: float
    r: float
    joints: tuple[float, float, float, float]


def pack_pose(x: float, y: float, z: float, r: float, joints: Iterable[float]) -> bytes:
    j = tuple(joints)
    return pack_floats(x, y, z, r, *j)


def unpack_pose(params: bytes) -> PoseReply:
    x, y, z, r, *joints = unpack_floats(params, 8, "GetPose")
    return PoseReply(x, y, z, r, (joints[0], joints[1], joints[2], joints[3]))


def pack_alarms(codes: Iterable[int]) -> bytes:
    mask = bytearray(ALARM_BYTES)
    for code in codes:
        if not 0 <= code < ALARM_BYTES * 8:
            raise ProtocolError(f"alarm code {code} outside 0..{ALARM_BYTES * 8 - 1}")
        mask[code >> 3] |= 1 << (code & 7)
    return bytes(mask)


def unpack_alarms(params: bytes) -> tuple[int, ...]:
    return tuple(
        index * 8 + bit for index, byte in enumerate(params) for bit in range(8) if byte >> bit & 1
    )


def unpack_version(params: bytes) -> tuple[int, ...]:
    if len(params) < 3:
        raise ProtocolError(f"GetDeviceVersion: expected at least 3 bytes, got {len(params)}")
    return tuple(params)


# --- request builders (what the client sends) -------------------------------------------


def get(cmd: Cmd) -> Frame:
    return Frame(cmd, Ctrl.GET)


def ptp(mode: PtpMode | int, x: float, y: float, z: float, r: float) -> Frame:
    return Frame(Cmd.PTP_CMD, Ctrl.QUEUED, pack_ptp(int(mode), x, y, z, r))


def gripper(enable: bool, grip: bool, *, queued: bool = True) -> Frame:
    return Frame(Cmd.GRIPPER, Ctrl.QUEUED if queued else Ctrl.SET, pack_u8(int(enable), int(grip)))


def suction(enable: bool, suck: bool, *, queued: bool = True) -> Frame:
    return Frame(
        Cmd.SUCTION_CUP, Ctrl.QUEUED if queued else Ctrl.SET, pack_u8(int(enable), int(suck))
    )


def wait_ms(milliseconds: int) -> Frame:
    return Frame(Cmd.WAIT_CMD, Ctrl.QUEUED, pack_u32(milliseconds))


def home() -> Frame:
    return Frame(Cmd.HOME_CMD, Ctrl.QUEUED, pack_u32(0))


def home_params(x: float, y: float, z: float, r: float) -> Frame:
    return Frame(Cmd.HOME_PARAMS, Ctrl.SET, pack_floats(x, y, z, r))


def end_effector_params(x_bias: float, y_bias: float, z_bias: float) -> Frame:
    return Frame(Cmd.END_EFFECTOR_PARAMS, Ctrl.SET, pack_floats(x_bias, y_bias, z_bias))


def ptp_joint_params(velocity: Iterable[float], acceleration: Iterable[float]) -> Frame:
    v, a = tuple(velocity), tuple(acceleration)
    if len(v) != 4 or len(a) != 4:
        raise ProtocolError("SetPTPJointParams needs 4 velocities and 4 accelerations")
    return Frame(Cmd.PTP_JOINT_PARAMS, Ctrl.SET, pack_floats(*v, *a))


def ptp_coordinate_params(xyz_vel: float, r_vel: float, xyz_acc: float, r_acc: float) -> Frame:
    return Frame(Cmd.PTP_COORDINATE_PARAMS, Ctrl.SET, pack_floats(xyz_vel, r_vel, xyz_acc, r_acc))


def ptp_jump_params(jump_height: float, z_limit: float) -> Frame:
    return Frame(Cmd.PTP_JUMP_PARAMS, Ctrl.SET, pack_floats(jump_height, z_limit))


def ptp_common_params(velocity_ratio: float, acceleration_ratio: float) -> Frame:
    return Frame(Cmd.PTP_COMMON_PARAMS, Ctrl.SET, pack_floats(velocity_ratio, acceleration_ratio))


def clear_alarms() -> Frame:
    return Frame(Cmd.ALARMS, Ctrl.SET)


def queue_control(cmd: Cmd) -> Frame:
    if cmd not in (Cmd.QUEUE_START, Cmd.QUEUE_STOP, Cmd.QUEUE_FORCE_STOP, Cmd.QUEUE_CLEAR):
        raise ProtocolError(f"{cmd!r} is not a queue control command")
    return Frame(cmd, Ctrl.SET)
