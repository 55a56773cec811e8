"""The arm service with arm faults on the real simulated arm: a dead link reported once (not at
every poll), reconnect through the service, busy while a call runs, and the calibration's
arm binding carried over when the operator connects another port."""

from __future__ import annotations

import pytest

from sorter_gui.cell.arm_service import ArmService
from sorter_gui.domain.arm import ArmRecovery, MoveMode, Pose
from sorter_gui.sim import SimArm

POLL_S = 0.05


class CountingArm(SimArm):
    """The simulated arm, counting the service's status polls (its pose reads)."""

    polls = 0

    def pose(self) -> Pose:
        self.polls += 1
        return super().pose()


@pytest.fixture
def arm(parts):
    arm = CountingArm(parts.world, time_scale=parts.config.arm.time_scale)
    return arm


@pytest.fixture
def service(arm):
    service = ArmService(arm, poll_interval_s=POLL_S)
    yield service
    service.stop()


def test_a_dead_link_is_reported_once_and_reconnect_restores_it(qtbot, service, arm):
    errors: list[str] = []
    service.error.connect(errors.append)
    with qtbot.waitSignal(service.connected_changed, timeout=5000):
        service.start()
    arm.drop_link()
    qtbot.waitUntil(lambda: len(errors) >= 1, timeout=5000)
    seen = arm.polls
    qtbot.waitUntil(lambda: arm.polls >= seen + 5, timeout=int(20 * POLL_S * 1000) + 5000)
    assert len(errors) == 1 and "link is down" in errors[0]
    future = service.reconnect(operator=False)
    qtbot.waitUntil(future.done, timeout=5000)
    recovery = future.result()
    assert isinstance(recovery, ArmRecovery) and recovery.serial == arm.identity().serial
    arm.drop_link()  # reported again: the error was cleared by the good polls after reconnect
    qtbot.waitUntil(lambda: len(errors) == 2, timeout=5000)


def test_busy_while_a_call_runs(qtbot, service, arm):
    with qtbot.waitSignal(service.connected_changed, timeout=5000):
        service.start()
    assert not service.busy
    service.set_control_enabled(True)
    arm.set_speed(20.0)
    future = service.call(
        lambda a: a.move_to(Pose(300.0, 0.0, 0.0, 0.0), MoveMode.MOVL), "slow move"
    )
    qtbot.waitUntil(lambda: service.busy, timeout=5000)
    qtbot.waitUntil(future.done, timeout=30000)
    qtbot.waitUntil(lambda: not service.busy, timeout=5000)


def test_another_port_keeps_the_calibrations_arm_binding(qtbot, parts):
    made: list[SimArm] = []

    def factory(port):  # type: ignore[no-untyped-def]
        made.append(SimArm(parts.world, time_scale=parts.config.arm.time_scale))
        return made[-1]

    parts.arm.expect_serial("SIM-OTHER", by="calibration cal.json")
    service = ArmService(parts.arm, factory=factory, poll_interval_s=POLL_S)
    errors: list[str] = []
    service.error.connect(errors.append)
    try:
        service.start(connect=False)
        with qtbot.waitSignal(service.connected_changed, timeout=5000) as blocker:
            service.connect_arm("/dev/ttyUSB1")
        assert blocker.args == [False]
        assert made and made[-1].expected_serial == "SIM-OTHER"
        assert "cal.json was made with arm #SIM-OTHER" in errors[-1]
    finally:
        service.stop()
