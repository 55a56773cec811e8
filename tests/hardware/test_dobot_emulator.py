"""The emulator over its pty, spoken to with raw frames through pyserial like a real port."""

from __future__ import annotations

import time
import types
from collections.abc import Iterator

import pytest
import serial
from dobot_fixtures import TIME_SCALE
from support import wait_until

from sorter_gui.domain.arm import GripperState, Pose
from sorter_gui.hardware.dobot import DobotEmulator, Faults
from sorter_gui.hardware.dobot import emulator as emulator_module
from sorter_gui.hardware.dobot import protocol as p


class Raw:
    """A bare pyserial client: write one frame, read the next valid frame."""

    def __init__(self, port: str) -> None:
        self.serial = serial.Serial(port, p.BAUDRATE, timeout=0.01)
        self.parser = p.FrameParser()

    def ask(self, frame: p.Frame, timeout_s: float = 0.5) -> p.Frame | None:
        self.serial.write(frame.encode())
        return self.read(timeout_s)

    def read(self, timeout_s: float = 0.5) -> p.Frame | None:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            for reply in self.parser.feed(self.serial.read(self.serial.in_waiting or 1)):
                return reply
        return None

    def close(self) -> None:
        self.serial.close()


def _received_at(emu: DobotEmulator, request: p.Frame) -> float:
    """When the emulator parsed the (last) ``request`` like this one, on its monotonic clock."""
    at = [t for f, t in zip(emu.received, emu.received_at, strict=True) if f.key == request.key]
    return at[-1]


def _reply_delays(monkeypatch: pytest.MonkeyPatch) -> list[float]:
    """The waits the emulator puts before its replies (injected delay, wire time), as it sleeps
    them: the delay checked as the emulator's own, not as the machine's."""
    delays: list[float] = []
    real = emulator_module.time

    def sleep(seconds: float) -> None:
        delays.append(seconds)
        real.sleep(seconds)

    monkeypatch.setattr(
        emulator_module, "time", types.SimpleNamespace(monotonic=real.monotonic, sleep=sleep)
    )
    return delays


@pytest.fixture
def raw() -> Iterator[tuple[DobotEmulator, Raw]]:
    with DobotEmulator(time_scale=TIME_SCALE) as emu:
        client = Raw(emu.port)
        yield emu, client
        client.close()


def test_get_pose_reply_is_the_documented_layout(raw: tuple[DobotEmulator, Raw]) -> None:
    _emu, client = raw
    client.serial.write(bytes.fromhex("AA AA 02 0A 00 F6"))  # the worked GetPose frame
    reply = client.read()
    assert reply is not None and reply.key == (10, 0x00)
    pose = p.unpack_pose(reply.params)
    assert (pose.x, pose.y, pose.z, pose.r) == (200.0, 0.0, 50.0, 0.0)
    assert len(reply.encode()) == 3 + 2 + 32 + 1


def test_queued_commands_wait_for_start_and_run_in_order(raw: tuple[DobotEmulator, Raw]) -> None:
    emu, client = raw
    acks = [
        client.ask(p.ptp(p.PtpMode.MOVJ_XYZ, 200, 0, 50, 0)),
        client.ask(p.gripper(True, True)),
        client.ask(p.ptp(p.PtpMode.MOVL_XYZ, 250, 40, 0, 5)),
    ]
    indices = [p.unpack_u64(a.params) for a in acks if a is not None]
    assert indices == [1, 2, 3]
    assert client.ask(p.get(p.Cmd.QUEUE_LEFT_SPACE)).params == p.pack_u32(29)  # type: ignore[union-attr]
    assert emu.executed == [] and emu.current_index == 0
    assert client.ask(p.queue_control(p.Cmd.QUEUE_START)) == p.Frame(240, 0x01)
    start_at = _received_at(emu, p.queue_control(p.Cmd.QUEUE_START))
    wait_until(lambda: emu.current_index == 3, 2.0, "the three commands to run")
    assert [e.index for e in emu.executed] == [1, 2, 3]
    # nothing ran before StartExec: each command started once the start had come in
    assert all(e.started >= start_at for e in emu.executed)
    assert emu.gripper is GripperState.CLOSED
    assert emu.pose == Pose(250, 40, 0, 5)
    reply = client.ask(p.get(p.Cmd.QUEUE_CURRENT_INDEX))
    assert reply is not None and p.unpack_u64(reply.params) == 3


def test_unreachable_target_alarms_and_pauses_the_queue(raw: tuple[DobotEmulator, Raw]) -> None:
    emu, client = raw
    client.ask(p.queue_control(p.Cmd.QUEUE_START))
    client.ask(p.ptp(p.PtpMode.MOVJ_XYZ, 400, 0, 0, 0))  # beyond the 320 mm reach
    client.ask(p.ptp(p.PtpMode.MOVJ_XYZ, 220, 0, 0, 0))
    wait_until(lambda: emu.alarms != (), 1.0, "the alarm")
    assert emu.current_index == 0 and emu.queue_length == 1  # paused, never executed
    alarms = client.ask(p.get(p.Cmd.ALARMS))
    assert alarms is not None and p.unpack_alarms(alarms.params) == (0x11,)
    assert client.ask(p.clear_alarms()) == p.Frame(20, 0x01)
    cleared_at = _received_at(emu, p.clear_alarms())
    wait_until(lambda: emu.current_index == 2, 1.0, "the queue to resume")
    assert [e.status for e in emu.executed] == ["alarm", "done"]
    # the queue held the second move until the alarm was cleared: it started only after that
    assert emu.executed[1].started >= cleared_at


def test_force_stop_aborts_the_motion_and_keeps_the_queue(raw: tuple[DobotEmulator, Raw]) -> None:
    emu, client = raw
    client.ask(p.ptp_coordinate_params(10, 10, 200, 200))  # slow: 100 mm takes 10 s (x scale)
    client.ask(p.ptp(p.PtpMode.MOVL_XYZ, 300, 0, 50, 0))
    client.ask(p.ptp(p.PtpMode.MOVL_XYZ, 250, 0, 50, 0))
    client.ask(p.queue_control(p.Cmd.QUEUE_START))
    wait_until(lambda: emu.pose.x > 201.0, 1.0, "the motion to get going")
    client.ask(p.queue_control(p.Cmd.QUEUE_FORCE_STOP))
    wait_until(lambda: not emu.is_moving, 1.0, "the motion to stop")
    stopped = emu.pose
    assert 200 < stopped.x < 300
    assert emu.executed[0].status == "aborted" and emu.queue_length == 1
    client.ask(p.queue_control(p.Cmd.QUEUE_CLEAR))
    assert emu.queue_length == 0 and emu.current_index == 0


def test_parameters_and_immediate_gripper_round_trip(raw: tuple[DobotEmulator, Raw]) -> None:
    emu, client = raw
    for frame in (
        p.ptp_jump_params(30, 90),
        p.ptp_common_params(50, 40),
        p.home_params(210, 5, 40, 0),
        p.end_effector_params(59.7, 0, 0),
        p.gripper(True, False, queued=False),
    ):
        assert client.ask(frame) == p.Frame(frame.cmd, frame.ctrl)
    assert p.unpack_floats(client.ask(p.get(p.Cmd.PTP_JUMP_PARAMS)).params, 2, "") == (30, 90)  # type: ignore[union-attr]
    assert emu.motion_params.velocity_ratio == 50
    assert emu.gripper is GripperState.OPEN
    name = client.ask(p.get(p.Cmd.DEVICE_NAME))
    assert name is not None and "Dobot" in p.unpack_string(name.params)


def test_bad_checksum_gets_no_reply(raw: tuple[DobotEmulator, Raw]) -> None:
    emu, client = raw
    frame = bytearray(p.get(p.Cmd.POSE).encode())
    frame[-1] ^= 0x55
    client.serial.write(bytes(frame))
    assert client.ask(p.get(p.Cmd.ALARMS)).key == (20, 0x00)  # type: ignore[union-attr]
    assert [f.cmd for f in emu.received] == [20]


def test_fault_injection_drops_and_corrupts_replies() -> None:
    with DobotEmulator(faults=Faults(drop_reply=0.3, corrupt_reply=0.3), seed=1) as emu:
        client = Raw(emu.port)
        answered = sum(client.ask(p.get(p.Cmd.POSE), timeout_s=0.05) is not None for _ in range(60))
        client.close()
    assert 10 < answered < 50  # about half survive
    assert emu.replies_dropped > 5


def test_forced_drop_and_delay(monkeypatch: pytest.MonkeyPatch) -> None:
    delays = _reply_delays(monkeypatch)
    with DobotEmulator(faults=Faults(delay_s=0.05)) as emu:
        client = Raw(emu.port)
        emu.drop_next_reply(p.Cmd.POSE)
        assert client.ask(p.get(p.Cmd.POSE), timeout_s=0.2) is None
        assert client.ask(p.get(p.Cmd.POSE)) is not None
        client.close()
    assert delays == [0.05]  # the delayed reply waited its 0.05 s; the dropped one was not sent


def test_vanished_port_fails_the_client() -> None:
    emu = DobotEmulator()
    emu.start()
    client = Raw(emu.port)
    assert client.ask(p.get(p.Cmd.POSE)) is not None
    emu.vanish()
    with pytest.raises(serial.SerialException):
        client.serial.write(p.get(p.Cmd.POSE).encode())
        client.serial.read(10)
    client.close()
    emu.stop()  # the arm itself (its queue thread) outlives its cable


def test_incremental_cartesian_modes_move_relative(raw: tuple[DobotEmulator, Raw]) -> None:
    emu, client = raw
    client.ask(p.queue_control(p.Cmd.QUEUE_START))
    client.ask(p.ptp(p.PtpMode.MOVL_INC, 20, -10, -30, 5))
    client.ask(p.ptp(p.PtpMode.JUMP_MOVL_XYZ, 250, 0, 0, 0))
    wait_until(lambda: emu.current_index == 2, 1.0, "both moves")
    assert [e.target for e in emu.executed] == [Pose(220, -10, 20, 5), Pose(250, 0, 0, 0)]


def test_wire_time_at_a_baud_rate(monkeypatch: pytest.MonkeyPatch) -> None:
    delays = _reply_delays(monkeypatch)
    with DobotEmulator(baudrate=9600) as emu:
        client = Raw(emu.port)
        assert client.ask(p.get(p.Cmd.POSE)) is not None
        client.close()
    # GetPose: 6 + 38 bytes of 10 bits (8N1) on the wire, 46 ms at 9600 baud, before the reply
    assert delays == [pytest.approx((6 + 38) * 10 / 9600)]
