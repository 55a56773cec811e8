"""DobotMagician against the emulator over the pty: every command, the startup sequence, safety
refusals, clear errors, lost replies, stop and emergency stop."""

from __future__ import annotations

import os
import select
import threading
import time
from collections.abc import Iterator
from types import SimpleNamespace

import dobot_fixtures
import pytest
from dobot_fixtures import TIME_SCALE, SilentPort, make_client
from serial.tools import list_ports
from support import wait_until

from sorter_gui.domain.arm import (
    ArmAlarm,
    ArmError,
    ArmLimitError,
    ArmLimits,
    ArmStopped,
    GripperState,
    MoveMode,
    PickParams,
    Pose,
)
from sorter_gui.hardware.dobot import DobotEmulator, DobotMagician, Faults, PortLost
from sorter_gui.hardware.dobot import protocol as p
from sorter_gui.hardware.dobot.link import auto_detect_port, find_dobot_ports
from sorter_gui.hardware.dobot.motion import motion_time_s

C = p.Cmd
emulator = dobot_fixtures.emulator  # the fixtures this module uses
dobot = dobot_fixtures.dobot


def keys(frames: list[p.Frame]) -> list[tuple[int, int]]:
    return [f.key for f in frames]


def test_startup_sequence(emulator: DobotEmulator, dobot: DobotMagician) -> None:
    assert dobot.info is not None and dobot.info.version == (3, 7, 0)
    sent = keys(emulator.received)
    sync = sent.index((C.WAIT_CMD, 3))
    waits = set(sent[sync + 1 :])  # waits for it (a pose read when it is slow to finish)
    assert {(C.QUEUE_CURRENT_INDEX, 0), (C.ALARMS, 0)} <= waits
    assert waits <= {(C.QUEUE_CURRENT_INDEX, 0), (C.ALARMS, 0), (C.POSE, 0)}
    assert sent[: sync + 1] == [
        (C.DEVICE_NAME, 0),
        (C.DEVICE_SN, 0),
        (C.DEVICE_VERSION, 0),
        (C.ALARMS, 1),  # clear alarms
        (C.QUEUE_STOP, 1),
        (C.QUEUE_CLEAR, 1),
        (C.QUEUE_START, 1),
        (C.HOME_PARAMS, 1),
        (C.PTP_JOINT_PARAMS, 1),
        (C.PTP_COORDINATE_PARAMS, 1),
        (C.PTP_JUMP_PARAMS, 1),
        (C.PTP_COMMON_PARAMS, 1),
        (C.GRIPPER, 1),  # pump off while idle
        (C.POSE, 0),
        (C.WAIT_CMD, 3),  # learns the queued index
    ]
    assert emulator.running and emulator.gripper is GripperState.OFF


def test_startup_clears_old_alarms_and_queue() -> None:
    with DobotEmulator(time_scale=TIME_SCALE) as emu:
        emu.raise_alarm(0x50)
        with make_client(emu) as arm:
            assert arm.alarms() == ()


def test_reads(emulator: DobotEmulator, dobot: DobotMagician) -> None:
    assert dobot.pose() == Pose(200.0, 0.0, 50.0, 0.0)
    assert dobot.joints()[0] == pytest.approx(0.0)
    assert dobot.alarms() == ()
    emulator.raise_alarm(0x11)
    emulator.raise_alarm(0x42)
    assert dobot.alarms() == (0x11, 0x42)
    dobot.clear_alarms()
    assert dobot.alarms() == () and emulator.alarms == ()


@pytest.mark.parametrize(
    ("mode", "ptp_mode"), [(MoveMode.JUMP, 0), (MoveMode.MOVJ, 1), (MoveMode.MOVL, 2)]
)
def test_move_modes_reach_the_emulator(
    emulator: DobotEmulator, dobot: DobotMagician, mode: MoveMode, ptp_mode: int
) -> None:
    target = Pose(240.0, -70.0, -30.0, 15.0)
    dobot.move_to(target, mode)
    last = emulator.executed[-1]
    assert last.cmd is C.PTP_CMD and last.mode == ptp_mode and last.status == "done"
    assert last.target == target and emulator.pose == target


def test_home_gripper_dwell_and_speed(emulator: DobotEmulator, dobot: DobotMagician) -> None:
    dobot.move_to(Pose(250.0, 50.0, 0.0, 0.0))
    dobot.home()
    assert emulator.executed[-1].cmd is C.HOME_CMD and emulator.pose == dobot.home_pose
    for state in (GripperState.CLOSED, GripperState.OPEN, GripperState.OFF):
        dobot.set_gripper(state)
        assert emulator.gripper is state and emulator.executed[-1].grip is state
    dobot.dwell(0.25)
    assert emulator.executed[-1].wait_ms == 250
    dobot.set_speed(120.0, 300.0)
    params = emulator.motion_params
    assert (params.xyz_velocity, params.xyz_acceleration) == (120.0, 300.0)


def test_pick_and_place_is_queued_as_one_cycle(
    emulator: DobotEmulator, dobot: DobotMagician
) -> None:
    before = len(emulator.executed)
    pick, drop = Pose(230.0, -50.0, -50.0, 170.0), Pose(170.0, 150.0, -20.0, 0.0)
    params = PickParams(grip_z_mm=-52.0, approach_z_mm=-20.0, drop_z_mm=-15.0, dwell_s=0.2)
    dobot.pick_and_place(pick, drop, params)
    cycle = emulator.executed[before:]
    steps = [(e.cmd, e.mode, e.grip, e.wait_ms) for e in cycle]
    assert steps == [
        (C.PTP_CMD, 0, None, None),
        (C.GRIPPER, None, GripperState.OPEN, None),
        (C.WAIT_CMD, None, None, 200),
        (C.PTP_CMD, 2, None, None),
        (C.GRIPPER, None, GripperState.CLOSED, None),
        (C.WAIT_CMD, None, None, 200),
        (C.PTP_CMD, 2, None, None),
        (C.PTP_CMD, 0, None, None),
        (C.GRIPPER, None, GripperState.OPEN, None),
        (C.WAIT_CMD, None, None, 200),
        (C.GRIPPER, None, GripperState.OFF, None),  # pump off: idle until the next cycle
    ]
    above, grasp, _, release = (e.target for e in cycle if e.cmd is C.PTP_CMD)
    assert above == Pose(230.0, -50.0, -20.0, -10.0)  # 170 deg turned by the 180 symmetry
    assert grasp == Pose(230.0, -50.0, -52.0, -10.0)
    assert release == Pose(170.0, 150.0, -15.0, -10.0)


def test_refused_targets_send_nothing(emulator: DobotEmulator, dobot: DobotMagician) -> None:
    sent = len(emulator.received)
    with pytest.raises(ArmLimitError, match="max_radius_mm 320"):
        dobot.move_to(Pose(330.0, 0.0, 0.0, 0.0))
    with pytest.raises(ArmLimitError, match="min_z_mm"):
        dobot.pick_and_place(
            Pose(230.0, 0.0, 0.0, 0.0), Pose(200.0, 0.0, 0.0), PickParams(grip_z_mm=-80)
        )
    with pytest.raises(ArmLimitError, match="min_radius_mm"):
        dobot.queue_move(Pose(0.0, 0.0, 0.0))
    assert len(emulator.received) == sent


def test_alarm_from_the_arm_stops_and_clears_the_queue(emulator: DobotEmulator) -> None:
    # the client allows 400 mm, the arm does not: the firmware raises alarm 0x11
    arm = make_client(emulator, limits=ArmLimits(max_radius_mm=400.0), motion_horizon=None)
    with arm:
        arm.queue_move(Pose(250.0, 0.0, 0.0, 0.0))
        far = arm.queue_move(Pose(380.0, 0.0, 0.0, 0.0))
        arm.queue_move(Pose(220.0, 30.0, 0.0, 0.0))
        with pytest.raises(ArmAlarm, match="0x11") as caught:
            arm.wait_for_index(far)
        assert caught.value.alarms == (0x11,)
        assert emulator.queue_length == 0  # the command after it will not run later
        with pytest.raises(ArmAlarm, match="clear them first"):
            arm.move_to(Pose(220.0, 30.0, 0.0, 0.0))
        arm.clear_alarms()
        arm.move_to(Pose(220.0, 30.0, 0.0, 0.0))
        assert emulator.pose == Pose(220.0, 30.0, 0.0, 0.0)
        assert [e.status for e in emulator.executed if e.cmd is C.PTP_CMD] == [
            "done",
            "alarm",
            "done",
        ]


def _written(port: SilentPort) -> list[tuple[int, int]]:
    """What a client wrote to a silent port (nobody else reads it), as frame keys."""
    data = b""
    while select.select([port.master], [], [], 0)[0]:
        data += os.read(port.master, 4096)
    return keys(p.FrameParser().feed(data))


def test_no_arm_on_the_port() -> None:
    port = SilentPort()
    try:
        arm = DobotMagician(port.path, request_timeout_s=0.1, retries=1)
        with pytest.raises(ArmError, match="no DOBOT answered on"):
            arm.connect()
        assert not arm.is_connected
        # it gave up after its tries, not waiting on: GetDeviceName sent 1 + retries times
        assert _written(port) == [p.get(C.DEVICE_NAME).key] * 2
    finally:
        port.close()


def test_port_talking_garbage() -> None:
    port = SilentPort(garbage=b"\x13\x37hello\xaa\x00")
    try:
        with pytest.raises(ArmError, match="talking, but not the DOBOT protocol"):
            DobotMagician(port.path, request_timeout_s=0.1, retries=1).connect()
    finally:
        port.close()


def test_missing_port() -> None:
    with pytest.raises(ArmError, match="cannot open the arm port /dev/no-such-dobot"):
        DobotMagician("/dev/no-such-dobot").connect()


def test_auto_detect_by_usb_ids(monkeypatch: pytest.MonkeyPatch) -> None:
    fake = [
        SimpleNamespace(device="/dev/ttyS0", vid=None, pid=None),
        SimpleNamespace(device="/dev/ttyUSB3", vid=0x1A86, pid=0x7523),
        SimpleNamespace(device="/dev/ttyACM0", vid=0x2341, pid=0x0043),  # an Arduino
    ]
    monkeypatch.setattr(list_ports, "comports", lambda: fake)
    assert auto_detect_port() == "/dev/ttyUSB3"
    fake.append(SimpleNamespace(device="/dev/ttyUSB0", vid=0x10C4, pid=0xEA60))
    assert find_dobot_ports() == ["/dev/ttyUSB0", "/dev/ttyUSB3"]
    with pytest.raises(ArmError, match="several possible DOBOT ports"):
        auto_detect_port()
    monkeypatch.setattr(list_ports, "comports", lambda: fake[:1])
    with pytest.raises(ArmError, match=r"no DOBOT found.*1A86:7523"):
        DobotMagician().connect()


def test_stray_bytes_before_every_reply_are_skipped() -> None:
    faults = Faults(stray_bytes=1.0)
    with DobotEmulator(time_scale=TIME_SCALE, faults=faults) as emu, make_client(emu) as arm:
        arm.move_to(Pose(250.0, 20.0, 0.0, 0.0))
        assert arm.pose() == Pose(250.0, 20.0, 0.0, 0.0)
        assert arm.link.garbage_bytes > 0


def test_lost_read_reply_is_retried(emulator: DobotEmulator, dobot: DobotMagician) -> None:
    emulator.drop_next_reply(C.POSE)
    before = sum(f.cmd == C.POSE for f in emulator.received)
    assert dobot.pose() == Pose(200.0, 0.0, 50.0, 0.0)
    assert sum(f.cmd == C.POSE for f in emulator.received) == before + 2


def test_lost_queued_ack_is_not_resent_when_the_command_was_enqueued(
    emulator: DobotEmulator, dobot: DobotMagician
) -> None:
    emulator.drop_next_reply(C.PTP_CMD)
    dobot.move_to(Pose(260.0, 10.0, 0.0, 0.0))
    ptps = [f for f in emulator.received if f.cmd == C.PTP_CMD]
    assert len(ptps) == 1
    assert [e.target for e in emulator.executed if e.cmd is C.PTP_CMD] == [
        Pose(260.0, 10.0, 0.0, 0.0)
    ]


def test_queued_command_lost_on_the_way_in_is_sent_again(
    emulator: DobotEmulator, dobot: DobotMagician
) -> None:
    emulator.lose_next_request(C.PTP_CMD)
    dobot.move_to(Pose(260.0, 10.0, 0.0, 0.0))
    assert sum(f.cmd == C.PTP_CMD for f in emulator.received) == 1  # the first never arrived
    assert [e.target for e in emulator.executed if e.cmd is C.PTP_CMD] == [
        Pose(260.0, 10.0, 0.0, 0.0)
    ]


def test_outstanding_queued_commands_are_bounded(emulator: DobotEmulator) -> None:
    with make_client(emulator, max_outstanding=6) as arm:
        for i in range(30):
            arm.queue_move(Pose(200.0 + (i % 2) * 40, 0.0, 0.0, 0.0), MoveMode.MOVJ)
        arm.wait_idle()
    assert emulator.max_queue_length <= 6
    assert sum(e.cmd is C.PTP_CMD for e in emulator.executed) == 30


def test_homing_silence_does_not_fail_the_wait() -> None:
    # at time scale 0.5 the firmware is quiet for 0.5 s: longer than 3 reads x 0.1 s
    with DobotEmulator(time_scale=0.5) as emu, make_client(emu, request_timeout_s=0.1) as arm:
        arm.home()
        assert arm.pose() == arm.home_pose


def test_vanished_port_is_a_clear_error_not_a_hang(
    emulator: DobotEmulator, dobot: DobotMagician
) -> None:
    link = dobot.link
    emulator.vanish()
    with pytest.raises(PortLost, match="lost the arm port"):
        dobot.pose()
    with pytest.raises(ArmError):
        dobot.move_to(Pose(250.0, 0.0, 0.0, 0.0))
    with pytest.raises(PortLost):
        dobot.emergency_stop()  # loud, never silently "done"
    assert link.timeouts == 0  # the port's loss was seen at once: no reply was waited out


def test_close_switches_the_pump_off(emulator: DobotEmulator, dobot: DobotMagician) -> None:
    dobot.set_gripper(GripperState.CLOSED)
    dobot.close()
    wait_until(lambda: emulator.gripper is GripperState.OFF, 1.0, "the pump to switch off")
    assert not dobot.is_connected


@pytest.fixture
def whole_queue(emulator: DobotEmulator) -> Iterator[DobotMagician]:
    """A client that queues several motions at once (no short horizon), to test what the
    firmware queue does with them."""
    with make_client(emulator, motion_horizon=None) as arm:
        yield arm


def _slow_moves(arm: DobotMagician) -> list[int]:
    arm.move_to(Pose(200.0, 0.0, 0.0, 0.0), MoveMode.MOVL)
    arm.set_speed(10.0)  # 100 mm: 10 s in the arm's time
    return [
        arm.queue_move(Pose(300.0, 0.0, 0.0, 0.0), MoveMode.MOVL),
        arm.queue_move(Pose(200.0, 0.0, 0.0, 0.0), MoveMode.MOVL),
        arm.queue_move(Pose(300.0, 0.0, 0.0, 0.0), MoveMode.MOVL),
    ]


def test_emergency_stop_during_a_long_move_stops_the_queue(
    emulator: DobotEmulator, whole_queue: DobotMagician
) -> None:
    indices = _slow_moves(whole_queue)
    errors: list[BaseException] = []
    waiter = threading.Thread(
        target=lambda: _catch(errors, whole_queue.wait_for_index, indices[-1])
    )
    waiter.start()
    wait_until(lambda: emulator.pose.x > 210.0, 10 * TIME_SCALE, "the long move to start")
    whole_queue.emergency_stop()
    waiter.join(10.0)  # a hang guard only: a waiter the e-stop missed ends with the moves
    assert not waiter.is_alive() and len(errors) == 1 and isinstance(errors[0], ArmStopped)
    assert whole_queue.last_estop_write_s is not None  # the force-stop frame went out
    # the client gives up at once; the device stops when its serial thread reads the command
    wait_until(
        lambda: emulator.queue_length == 0 and not emulator.is_moving, 1.0, "the device to stop"
    )
    stopped = emulator.pose
    assert 210.0 < stopped.x < 300.0
    ran = emulator.executed
    assert ran[-1].status == "aborted" and ran[-1].index == indices[0]
    # as long as the rest of the queued moves would take in the emulator's time: had any of
    # them been left to run, it would have moved the arm by now
    far, near = Pose(300.0, 0.0, 0.0, 0.0), Pose(200.0, 0.0, 0.0, 0.0)
    legs = [(stopped, far), (far, near), (near, far)]
    params = emulator.motion_params
    time.sleep(sum(motion_time_s(a, b, MoveMode.MOVL, params) for a, b in legs) * TIME_SCALE)
    assert emulator.executed == ran and emulator.pose == stopped
    whole_queue.set_speed(200.0)
    whole_queue.move_to(Pose(250.0, 0.0, 0.0, 0.0))  # restarts the queue
    assert emulator.pose == Pose(250.0, 0.0, 0.0, 0.0)


def test_emergency_stop_does_not_wait_behind_a_blocked_request(emulator: DobotEmulator) -> None:
    with make_client(emulator, request_timeout_s=1.0) as arm:
        emulator.drop_next_reply(C.POSE, count=3)  # the reader waits 3 x 1 s for nothing
        errors: list[BaseException] = []
        reader = threading.Thread(target=lambda: _catch(errors, arm.pose))
        before = len(emulator.received)
        reader.start()
        wait_until(lambda: emulator.replies_dropped >= 1, 5.0, "the read to be in flight")
        arm.emergency_stop()
        reader.join(10.0)  # a hang guard only
    assert arm.last_estop_write_s is not None  # the force-stop frame went out
    assert isinstance(errors[0], ArmStopped)
    sent = keys(emulator.received)[before:]
    assert (C.QUEUE_FORCE_STOP, 1) in sent
    # it did not wait behind the read: the force-stop came while the read's first try was
    # still waiting for its (dropped) reply, before any retry (each waits 1 s first)
    ahead = sent[: sent.index((C.QUEUE_FORCE_STOP, 1))]
    assert [k for k in ahead if k[0] == C.POSE] == [p.get(C.POSE).key]


def test_stop_finishes_the_current_move_and_drops_the_rest(
    emulator: DobotEmulator, whole_queue: DobotMagician
) -> None:
    whole_queue.move_to(Pose(200.0, 0.0, 0.0, 0.0), MoveMode.MOVL)
    whole_queue.set_speed(50.0)
    first = whole_queue.queue_move(Pose(260.0, 0.0, 0.0, 0.0), MoveMode.MOVL)
    last = whole_queue.queue_move(Pose(200.0, 80.0, 0.0, 0.0), MoveMode.MOVL)
    wait_until(lambda: emulator.is_moving, 1.0, "the first move to start")
    whole_queue.stop()
    whole_queue.wait_for_index(first)
    with pytest.raises(ArmStopped, match="stopped before"):
        whole_queue.wait_for_index(last)
    assert emulator.pose == Pose(260.0, 0.0, 0.0, 0.0)
    assert [e.status for e in emulator.executed if e.cmd is C.PTP_CMD][-1] == "done"
    whole_queue.set_speed(200.0)
    whole_queue.move_to(Pose(220.0, 0.0, 0.0, 0.0))


def _catch(errors: list[BaseException], call, *args) -> None:  # type: ignore[no-untyped-def]
    try:
        call(*args)
    except BaseException as exc:
        errors.append(exc)


@pytest.mark.parametrize("how", ["estop", "stop"])
def test_lost_ack_after_a_cleared_queue_is_still_decided_right(
    emulator: DobotEmulator, whole_queue: DobotMagician, how: str
) -> None:
    whole_queue.move_to(Pose(200.0, 0.0, 0.0, 0.0), MoveMode.MOVL)
    whole_queue.set_speed(20.0)
    whole_queue.queue_move(Pose(300.0, 0.0, 0.0, 0.0), MoveMode.MOVL)
    whole_queue.queue_move(Pose(200.0, 50.0, 0.0, 0.0), MoveMode.MOVL)  # cleared, never finishes
    wait_until(lambda: emulator.is_moving, 1.0, "the move to start")
    whole_queue.emergency_stop() if how == "estop" else whole_queue.stop()
    wait_until(lambda: not emulator.is_moving, 100 * TIME_SCALE, "the arm to stand still")
    whole_queue.set_speed(200.0)
    emulator.drop_next_reply(C.PTP_CMD)  # enqueued, but the ack is lost
    whole_queue.move_to(Pose(250.0, -30.0, 0.0, 0.0))
    emulator.lose_next_request(C.PTP_CMD)  # never arrives at all
    whole_queue.move_to(Pose(230.0, 30.0, 0.0, 0.0))
    done = [e.target for e in emulator.executed if e.cmd is C.PTP_CMD and e.status == "done"]
    assert done[-2:] == [Pose(250.0, -30.0, 0.0, 0.0), Pose(230.0, 30.0, 0.0, 0.0)]
    assert Pose(200.0, 50.0, 0.0, 0.0) not in done


def test_built_from_the_app_config(emulator: DobotEmulator) -> None:
    from sorter_gui.config import ArmConfig

    config = ArmConfig(backend="dobot", port=emulator.port, speed_mm_s=150.0, jump_height_mm=30.0)
    with DobotMagician.from_config(config, time_scale=TIME_SCALE) as arm:
        assert arm.port == emulator.port
    params = emulator.motion_params
    assert (params.xyz_velocity, params.jump_height) == (150.0, 30.0)


def test_left_space_and_suction(emulator: DobotEmulator, dobot: DobotMagician) -> None:
    assert dobot.queue_left_space() == emulator.queue_capacity
    dobot.set_suction(True)
    assert emulator.executed[-1].cmd is C.SUCTION_CUP
    dobot.set_suction(False)
    assert [f.params for f in emulator.received if f.cmd == C.SUCTION_CUP] == [
        b"\x01\x01",
        b"\x00\x00",
    ]


def test_nothing_queued_before_an_emergency_stop_reaches_the_arm_after_it(
    emulator: DobotEmulator, dobot: DobotMagician
) -> None:
    errors: list[BaseException] = []

    def keep_queueing() -> None:
        try:
            for i in range(1000):
                dobot.queue_move(Pose(200.0 + (i % 2) * 60, 0.0, 0.0, 0.0), MoveMode.MOVJ)
        except BaseException as exc:
            errors.append(exc)

    sender = threading.Thread(target=keep_queueing)
    sender.start()
    wait_until(lambda: emulator.current_index > 5, 2.0, "moves to be running")
    dobot.emergency_stop()
    sender.join(2.0)
    assert not sender.is_alive() and isinstance(errors[0], ArmStopped)
    sent = keys(emulator.received)
    first_stop = sent.index((C.QUEUE_FORCE_STOP, 1))
    assert (C.PTP_CMD, 3) not in sent[first_stop:]
    assert emulator.queue_length == 0
