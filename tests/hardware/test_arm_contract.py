"""The behaviour every :class:`Arm` backend shares, run over the DOBOT client on its emulator
(over the pty) and over the simulated arm."""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass

import pytest
from dobot_fixtures import make_client
from support import wait_until

from sorter_gui.domain.angles import grasp_angle_error
from sorter_gui.domain.arm import (
    ArmAlarm,
    ArmIdentityError,
    ArmInfo,
    ArmLimitError,
    ArmRecovery,
    ArmStopped,
    GripperState,
    MoveMode,
    PickParams,
    Pose,
)
from sorter_gui.hardware.arm import Arm
from sorter_gui.hardware.dobot import DobotEmulator
from sorter_gui.hardware.dobot import protocol as p
from sorter_gui.hardware.dobot.motion import motion_time_s

TIME_SCALE = 0.05
START = Pose(220.0, 0.0, 0.0, 0.0)


@dataclass
class Backend:
    arm: Arm
    raise_alarm: Callable[[int], None]
    time_scale: float
    #: the waits the arm itself ran to their end so far, in its own (unscaled) seconds
    waits: Callable[[], list[float]]
    #: the seconds (the arm's own) a move takes on the timing the arm now runs moves with
    motion_time: Callable[[Pose, Pose, MoveMode], float]


def _dobot() -> Iterator[Backend]:
    with DobotEmulator(time_scale=TIME_SCALE) as emu:
        arm = make_client(emu)
        with arm:
            yield Backend(
                arm,
                emu.raise_alarm,
                TIME_SCALE,
                waits=lambda: [
                    e.wait_ms / 1000
                    for e in emu.executed
                    if e.cmd is p.Cmd.WAIT_CMD and e.status == "done"
                ],
                motion_time=lambda a, b, mode: motion_time_s(a, b, mode, emu.motion_params),
            )


def _sim() -> Iterator[Backend]:
    from sorter_gui.sim import SimArm, SimWorld

    class NotingSimArm(SimArm):
        """The simulated arm, noting each wait on its clock that ran to its end."""

        waited: list[float]

        def _wait(self, seconds: float, what: str) -> None:
            super()._wait(seconds, what)  # raises ArmStopped when cut short
            self.waited.append(seconds)

    arm = NotingSimArm(SimWorld(), time_scale=TIME_SCALE)
    arm.waited = []
    with arm:
        yield Backend(
            arm,
            arm.raise_alarm,
            TIME_SCALE,
            waits=lambda: list(arm.waited),
            motion_time=lambda a, b, mode: arm.motion_time(a, b, mode) / arm.time_scale,
        )


@pytest.fixture(params=["dobot-emulator", "sim"])
def backend(request: pytest.FixtureRequest) -> Iterator[Backend]:
    factory = {"dobot-emulator": _dobot, "sim": _sim}[request.param]
    yield from factory()


def close_to(a: Pose, b: Pose, mm: float = 0.5, deg: float = 0.5) -> bool:
    return a.distance_to(b) <= mm and abs(((a.r - b.r) + 180) % 360 - 180) <= deg


def test_connected_inside_the_context(backend: Backend) -> None:
    assert backend.arm.is_connected


def test_close_disconnects(backend: Backend) -> None:
    backend.arm.close()
    assert not backend.arm.is_connected


@pytest.mark.parametrize("mode", list(MoveMode))
def test_move_reaches_the_target(backend: Backend, mode: MoveMode) -> None:
    target = Pose(250.0, 60.0, -30.0, 20.0)
    backend.arm.move_to(target, mode)
    assert close_to(backend.arm.pose(), target)


def test_home_ends_inside_the_workspace(backend: Backend) -> None:
    backend.arm.move_to(START)
    backend.arm.home()
    assert backend.arm.limits.violation(backend.arm.pose()) is None


@pytest.mark.parametrize(
    ("target", "limit"),
    [
        (Pose(60, 0, 0, 0), "min_radius_mm"),
        (Pose(330, 40, 0, 0), "max_radius_mm"),
        (Pose(200, 0, -90, 0), "min_z_mm"),
        (Pose(200, 0, 160, 0), "max_z_mm"),
        (Pose(0, 220, 0, -90), "rotation j4"),
    ],
)
def test_refused_target_names_the_limit_and_nothing_moves(
    backend: Backend, target: Pose, limit: str
) -> None:
    backend.arm.move_to(START)
    with pytest.raises(ArmLimitError, match=limit):
        backend.arm.move_to(target)
    assert close_to(backend.arm.pose(), START)


def test_pick_and_place_ends_released_above_the_drop(backend: Backend) -> None:
    params = PickParams(dwell_s=0.1)
    pick, drop = Pose(230.0, -50.0, -50.0, 30.0), Pose(170.0, 150.0, -20.0, 0.0)
    backend.arm.pick_and_place(pick, drop, params)
    pose = backend.arm.pose()
    assert math.isclose(pose.x, drop.x, abs_tol=0.5) and math.isclose(pose.y, drop.y, abs_tol=0.5)
    assert math.isclose(pose.z, params.drop_z_mm, abs_tol=0.5)


def test_pick_and_place_turns_the_gripper_with_the_180_degree_symmetry(backend: Backend) -> None:
    # r = 170 at base angle -20 is j4 = 190, outside the servo range; r = -10 grips the same
    pick, drop = Pose(235.0, -85.0, -50.0, 170.0), Pose(235.0, -85.0, -20.0, 0.0)
    backend.arm.pick_and_place(pick, drop, PickParams(dwell_s=0.0))
    pose = backend.arm.pose()
    assert backend.arm.limits.violation(pose) is None
    assert grasp_angle_error(pose.r, pick.r) == pytest.approx(0.0, abs=0.5)


def test_pick_and_place_checks_every_target_before_moving(backend: Backend) -> None:
    backend.arm.move_to(START)
    with pytest.raises(ArmLimitError, match="max_radius_mm"):
        backend.arm.pick_and_place(Pose(230, 0, -50, 0), Pose(400, 0, -20, 0))
    assert close_to(backend.arm.pose(), START)


@pytest.mark.parametrize("state", list(GripperState))
def test_gripper_states(backend: Backend, state: GripperState) -> None:
    backend.arm.set_gripper(state)


def test_dwell_takes_the_scaled_time(backend: Backend) -> None:
    before = len(backend.waits())
    backend.arm.dwell(1.0)
    # the arm itself waited the whole second (of its own time, scaled) before dwell returned
    assert backend.waits()[before:] == [pytest.approx(1.0)]
    with pytest.raises(ValueError, match="dwell"):
        backend.arm.dwell(-1.0)


def test_set_speed_changes_the_motion_time(backend: Backend) -> None:
    arm = backend.arm
    arm.move_to(START, MoveMode.MOVL)
    with pytest.raises(ValueError, match="speed"):
        arm.set_speed(0.0)
    target = Pose(300.0, 0.0, 0.0, 0.0)
    before = backend.motion_time(START, target, MoveMode.MOVL)
    arm.set_speed(25.0, 1000.0)
    # the arm now runs the move on the new speed: 80 mm at 25 mm/s, ramps at 1000 mm/s^2
    assert backend.motion_time(START, target, MoveMode.MOVL) == pytest.approx(80 / 25 + 25 / 1000)
    assert before < 80 / 25
    arm.move_to(target, MoveMode.MOVL)
    assert close_to(arm.pose(), target)


def test_alarm_blocks_motion_until_cleared(backend: Backend) -> None:
    arm = backend.arm
    arm.move_to(START)
    backend.raise_alarm(0x40)
    assert 0x40 in arm.alarms()
    with pytest.raises(ArmAlarm) as caught:
        arm.move_to(Pose(260.0, 30.0, 0.0, 0.0))
    assert 0x40 in caught.value.alarms
    assert close_to(arm.pose(), START)
    arm.clear_alarms()
    assert arm.alarms() == ()
    arm.move_to(Pose(260.0, 30.0, 0.0, 0.0))


def test_emergency_stop_from_another_thread_aborts_the_motion(backend: Backend) -> None:
    arm = backend.arm
    arm.move_to(START, MoveMode.MOVL)
    arm.set_speed(10.0)
    target = Pose(300.0, 0.0, 0.0, 0.0)  # 80 mm at 10 mm/s: 8 s x scale
    outcome: list[BaseException | None] = []

    def run() -> None:
        try:
            arm.move_to(target, MoveMode.MOVL)
            outcome.append(None)
        except BaseException as exc:
            outcome.append(exc)

    mover = threading.Thread(target=run)
    mover.start()
    wait_until(lambda: arm.pose().x > START.x + 5, 8 * backend.time_scale, "the motion to start")
    arm.emergency_stop()
    mover.join(timeout=2.0)
    assert not mover.is_alive()
    assert len(outcome) == 1 and isinstance(outcome[0], ArmStopped)
    stopped = arm.pose()
    assert START.x + 5 < stopped.x < target.x - 5
    time.sleep(2 * backend.time_scale)  # 2 s of arm time: at 10 mm/s it would go 20 mm
    assert close_to(arm.pose(), stopped, mm=0.1)
    arm.set_speed(200.0)
    arm.move_to(START)  # usable again after the stop
    assert close_to(arm.pose(), START)


def test_identity_is_the_arms_own_serial_number(backend: Backend) -> None:
    info = backend.arm.identity()
    assert isinstance(info, ArmInfo) and info.serial and info.model
    assert backend.arm.identity() == info


def test_another_arm_is_refused_at_connect(backend: Backend) -> None:
    arm = backend.arm
    serial = arm.identity().serial
    arm.close()
    arm.expect_serial("NOT-" + serial, by="calibration cal.json")
    with pytest.raises(ArmIdentityError, match=f"is #{serial}"):
        arm.connect()
    assert not arm.is_connected
    arm.expect_serial(serial, by="calibration cal.json")
    arm.connect()
    arm.move_to(START)


def test_a_linear_move_past_the_base_axis_or_out_of_the_base_range_is_refused(
    backend: Backend,
) -> None:
    arm = backend.arm
    arm.move_to(Pose(200.0, 0.0, 0.0, 0.0), MoveMode.MOVL)
    with pytest.raises(ArmLimitError, match=r"passes 5\.0 mm from the base axis"):
        arm.move_to(Pose(-200.0, 10.0, 0.0, 177.0), MoveMode.MOVL)
    with pytest.raises(ArmLimitError, match=r"base rotation 177\.1 deg"):
        arm.move_to(Pose(-200.0, 10.0, 0.0, 177.0), MoveMode.JUMP)
    assert close_to(arm.pose(), Pose(200.0, 0.0, 0.0, 0.0))


def test_reconnect_reports_the_arm_state(backend: Backend) -> None:
    arm = backend.arm
    arm.move_to(START)
    recovery = arm.reconnect()
    assert isinstance(recovery, ArmRecovery)
    assert close_to(recovery.pose, START) and recovery.alarms == ()
    assert recovery.operation_finished and not recovery.queue_running
    assert recovery.serial == arm.identity().serial
    arm.move_to(Pose(260.0, 30.0, 0.0, 0.0))  # usable after it


def test_an_alarm_mid_motion_stops_it_and_names_the_code(backend: Backend) -> None:
    arm = backend.arm
    arm.move_to(START, MoveMode.MOVL)
    arm.set_speed(10.0)
    target = Pose(300.0, 0.0, 0.0, 0.0)  # 8 s x scale
    outcome: list[BaseException | None] = []

    def run() -> None:
        try:
            arm.move_to(target, MoveMode.MOVL)
            outcome.append(None)
        except BaseException as exc:
            outcome.append(exc)

    mover = threading.Thread(target=run)
    mover.start()
    wait_until(lambda: arm.pose().x > START.x + 5, 8 * backend.time_scale, "the motion to start")
    backend.raise_alarm(0x50)
    mover.join(timeout=3.0)
    assert len(outcome) == 1 and isinstance(outcome[0], ArmAlarm), outcome
    assert outcome[0].alarms == (0x50,)
    assert arm.pose().x < target.x - 5
    assert arm.reconnect().alarms == (0x50,)
    arm.clear_alarms()
    arm.set_speed(200.0)
    arm.move_to(target, MoveMode.MOVL)
    assert close_to(arm.pose(), target)
