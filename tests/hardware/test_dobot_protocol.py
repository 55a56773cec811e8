"""Frames, checksum, parameter layouts and the streaming parser, against the worked frames."""

from __future__ import annotations

import struct

import pytest

from sorter_gui.hardware.dobot import protocol as p

WORKED = {
    "GetPose": (p.get(p.Cmd.POSE), "AA AA 02 0A 00 F6"),
    "SetPTPCmd MOVJ 200,0,50,0 queued": (
        p.ptp(p.PtpMode.MOVJ_XYZ, 200, 0, 50, 0),
        "AA AA 13 54 03 01 00 00 48 43 00 00 00 00 00 00 48 42 00 00 00 00 93",
    ),
    "SetEndEffectorGripper 1/1 queued": (p.gripper(True, True), "AA AA 04 3F 03 01 01 BC"),
    "SetQueuedCmdClear": (p.queue_control(p.Cmd.QUEUE_CLEAR), "AA AA 02 F5 01 0A"),
    "GetQueuedCmdCurrentIndex": (p.get(p.Cmd.QUEUE_CURRENT_INDEX), "AA AA 02 F6 00 0A"),
}


@pytest.mark.parametrize("name", sorted(WORKED))
def test_worked_frames_are_byte_exact(name: str) -> None:
    frame, expected = WORKED[name]
    assert frame.encode() == bytes.fromhex(expected)
    assert p.decode_frame(bytes.fromhex(expected)) == frame


def test_checksum_zeroes_the_payload_sum() -> None:
    payload = bytes([0x54, 0x03, 0x01, 0xFF, 0x80])
    assert (sum(payload) + p.checksum(payload)) & 0xFF == 0
    assert p.checksum(b"\x0a\x00") == 0xF6


@pytest.mark.parametrize(
    ("data", "problem"),
    [
        (bytes.fromhex("AA AA 02 0A 00 F7"), "checksum"),
        (bytes.fromhex("AB AA 02 0A 00 F6"), "header"),
        (bytes.fromhex("AA AA 01 0A 00 F6"), "length byte"),
        (bytes.fromhex("AA AA 03 0A 00 F6"), "length byte says"),
    ],
)
def test_decode_names_the_problem(data: bytes, problem: str) -> None:
    with pytest.raises(p.ProtocolError, match=problem):
        p.decode_frame(data)


def test_encode_refuses_oversized_params() -> None:
    with pytest.raises(p.ProtocolError, match="exceed"):
        p.encode_frame(1, 0, bytes(0xA8))


def test_parser_resynchronises_on_garbage_bad_checksums_and_split_reads() -> None:
    good = [p.get(p.Cmd.POSE), p.ptp(0, 250, -30, -40, 15), p.get(p.Cmd.ALARMS)]
    corrupted = bytearray(good[1].encode())
    corrupted[-1] ^= 0xFF
    stream = (
        b"\x00\xaa\x13garbage\xaa"
        + good[0].encode()
        + bytes(corrupted)
        + b"\xaa\xaa\xff\xaa"  # impossible length
        + good[1].encode()
        + b"\xaa"
        + good[2].encode()
    )
    parser = p.FrameParser()
    frames = []
    for i in range(0, len(stream), 3):  # arrives in small pieces
        frames += parser.feed(stream[i : i + 3])
    assert frames == good
    assert parser.bad_checksums == 1
    assert parser.discarded > 0
    assert parser.pending() == 0


def test_parser_keeps_a_trailing_half_header() -> None:
    parser = p.FrameParser()
    data = p.get(p.Cmd.POSE).encode()
    assert parser.feed(b"\x01\x02" + data[:1]) == []
    assert parser.feed(data[1:]) == [p.get(p.Cmd.POSE)]


def test_pose_layout_is_eight_little_endian_floats() -> None:
    params = struct.pack("<8f", 200.5, -10.25, 30.0, 45.0, 1.0, 2.0, 3.0, 4.0)
    pose = p.unpack_pose(params)
    assert (pose.x, pose.y, pose.z, pose.r) == (200.5, -10.25, 30.0, 45.0)
    assert pose.joints == (1.0, 2.0, 3.0, 4.0)
    with pytest.raises(p.ProtocolError, match="GetPose"):
        p.unpack_pose(params[:20])


def test_alarm_bitmask_byte_and_bit_of_each_code() -> None:
    mask = p.pack_alarms([0x11, 0x40, 0x53])
    assert len(mask) == 16
    assert mask[0x11 >> 3] == 1 << (0x11 & 7)
    assert mask[0x40 >> 3] == 1
    assert p.unpack_alarms(mask) == (0x11, 0x40, 0x53)
    assert p.unpack_alarms(bytes(16)) == ()
    assert "unreachable" in p.describe_alarms([0x11])


def test_parameter_layouts() -> None:
    assert p.wait_ms(300).params == struct.pack("<I", 300)
    assert p.wait_ms(300).ctrl == p.Ctrl.QUEUED
    assert p.unpack_u64(struct.pack("<Q", 2**40 + 7)) == 2**40 + 7
    assert p.ptp_jump_params(20, 100).params == struct.pack("<2f", 20, 100)
    assert p.ptp_coordinate_params(200, 100, 200, 100).params == struct.pack(
        "<4f", 200, 100, 200, 100
    )
    assert p.ptp_joint_params([1] * 4, [2] * 4).params == struct.pack("<8f", *[1] * 4, *[2] * 4)
    assert p.ptp_common_params(50, 60).cmd == p.Cmd.PTP_COMMON_PARAMS
    assert p.gripper(False, False).params == b"\x00\x00"
    assert p.suction(True, False, queued=False).key == (62, 0x01)
    assert p.clear_alarms().key == (20, 0x01)  # the firmware clears on id 20, not 21
    assert p.home().params == b"\x00\x00\x00\x00"
    assert p.home_params(200, 0, 50, 0).key == (30, 0x01)
    assert p.end_effector_params(59.7, 0, 0).key == (60, 0x01)
    assert p.unpack_string(b"Dobot\x00junk") == "Dobot"
    assert p.unpack_version(bytes([3, 7, 0, 1])) == (3, 7, 0, 1)
    with pytest.raises(p.ProtocolError):
        p.queue_control(p.Cmd.POSE)


def test_a_corrupted_length_byte_does_not_swallow_the_frames_behind_it() -> None:
    parser = p.FrameParser()
    bogus = bytearray(p.get(p.Cmd.POSE).encode())
    bogus[2] = 0x90  # claims 144 bytes follow
    assert parser.feed(bytes(bogus)) == []  # could still be a long frame arriving
    assert parser.feed(p.get(p.Cmd.ALARMS).encode()) == [p.get(p.Cmd.ALARMS)]
    assert parser.discarded == len(bogus)


def test_discard_partial_drops_an_incomplete_frame() -> None:
    parser = p.FrameParser()
    assert parser.feed(p.get(p.Cmd.POSE).encode()[:4]) == []
    assert parser.discard_partial() == 4
    assert parser.feed(p.get(p.Cmd.POSE).encode()) == [p.get(p.Cmd.POSE)]
