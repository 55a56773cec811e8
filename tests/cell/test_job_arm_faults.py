"""Arm faults during a sorting job on the simulated cell: the link drops or an alarm stops the
arm mid-pick; the job pauses with the arm's state in its reason (it does not fault), resumes
after reconnecting, never re-sends the pick blindly, and still clears the table."""

from __future__ import annotations

import threading

import pytest

from sorter_gui.cell.job import JobState, SortJob
from sorter_gui.cell.job_cli import DirectArm, direct_capture
from sorter_gui.cell.planner_service import plan_function
from sorter_gui.domain.arm import GripperState
from sorter_gui.sim.cell_config import job_budget_s, pick_seconds


@pytest.fixture
def table() -> str:
    """The kind table: each test ends with the job clearing the table after the fault."""
    return "apart"


class Watcher:
    def __init__(self) -> None:
        self.reasons: list[tuple[JobState, str]] = []
        self._changed = threading.Condition()

    def state_changed(self, state, reason):
        with self._changed:
            self.reasons.append((state, reason))
            self._changed.notify_all()

    def paused_with(self, text: str, after: int, timeout_s: float) -> str:
        """Wait for a pause (the ``after``-th state change or later) whose reason has ``text``."""

        def found() -> str | None:
            for state, reason in self.reasons[after:]:
                if state is JobState.PAUSED and text in reason:
                    return reason
            return None

        with self._changed:
            assert self._changed.wait_for(found, timeout_s), (text, self.reasons[after:])
            return found() or ""


class FaultOnce(DirectArm):
    """The real simulated arm; on the second pick a fault strikes once the part is held."""

    def __init__(self, arm, fault) -> None:  # type: ignore[no-untyped-def]
        super().__init__(arm)
        self.fault = fault
        self.calls = 0
        self.reconnects = 0

    def pick_and_place(self, pick, drop, params):  # type: ignore[no-untyped-def]
        self.calls += 1
        if self.calls == 2:
            world = self.arm.world

            def strike() -> None:
                held = threading.Event()
                for _ in range(10_000):  # at most 10 s: the grasp comes within one pick
                    if world.held is not None or held.wait(0.001):
                        break
                self.fault(self.arm)

            threading.Thread(target=strike, daemon=True).start()
        super().pick_and_place(pick, drop, params)

    def reconnect(self):  # type: ignore[no-untyped-def]
        self.reconnects += 1
        return super().reconnect()


def _run(cell, arm, events):  # type: ignore[no-untyped-def]
    job = SortJob(
        cell.job_settings(),
        capture=direct_capture(cell.camera),
        detect=cell.detector.detect,
        plan_fn=plan_function(cell.config.planner),
        arm=arm,
        listener=events,
    )
    result: dict = {}
    runner = threading.Thread(target=lambda: result.update(job.run()))
    runner.start()
    return job, runner, result


def _open(parts):  # type: ignore[no-untyped-def]
    parts.camera.open()
    parts.arm.connect()


def test_a_dropped_link_pauses_the_job_and_it_resumes_without_a_double_pick(parts, config):
    _open(parts)
    try:
        arm = FaultOnce(parts.arm, lambda a: a.drop_link())
        events = Watcher()
        job, runner, summary = _run(parts, arm, events)
        budget = job_budget_s(parts.arm, config, len(parts.world.parts))
        reason = events.paused_with("arm link fault: ", 0, budget)
        assert "the link is down" in reason
        seen = len(events.reasons)
        job.resume()  # the operator: reconnect; the pick was cut short with the part held
        wait = pick_seconds(parts.arm, config) + 5.0
        reason = events.paused_with("pick cut short with the gripper closed", seen, wait)
        assert "gripper closed" in reason and job.state is JobState.PAUSED
        parts.arm.set_gripper(GripperState.OPEN)  # the operator lets the part go
        job.resume()
        runner.join(budget + wait)
        assert not runner.is_alive()
    finally:
        parts.arm.close()
        parts.camera.close()
    assert summary["state"] == "done" and summary["reason"] == "table clear", summary
    assert parts.world.parts == () and parts.world.held is None
    assert arm.reconnects == 2
    states = [s for s, _ in events.reasons]
    assert JobState.FAULTED not in states
    assert any(r.startswith("arm back: ") for _, r in events.reasons)


def test_an_alarm_pauses_the_job_until_it_is_cleared(parts, config):
    _open(parts)
    try:
        arm = FaultOnce(parts.arm, lambda a: a.raise_alarm(0x50))
        events = Watcher()
        job, runner, summary = _run(parts, arm, events)
        budget = job_budget_s(parts.arm, config, len(parts.world.parts))
        assert events.paused_with("arm alarm: ", 0, budget)
        seen = len(events.reasons)
        job.resume()  # not cleared yet: paused again, naming the alarm
        assert "0x50" in events.paused_with("alarms still active", seen, 5.0)
        parts.arm.clear_alarms()
        # the alarm stopped the arm mid-cycle, the part in its jaws: open them first
        assert parts.world.held is not None
        seen = len(events.reasons)
        job.resume()
        events.paused_with("gripper closed", seen, 5.0)
        parts.arm.set_gripper(GripperState.OPEN)
        job.resume()
        runner.join(budget)
        assert not runner.is_alive()
    finally:
        parts.arm.close()
        parts.camera.close()
    assert summary["state"] == "done" and summary["reason"] == "table clear", summary
    assert parts.world.parts == ()


class LinkDownBeforeSecondPick(DirectArm):
    """The link drops just before the second pick is sent (nothing held)."""

    def __init__(self, arm) -> None:  # type: ignore[no-untyped-def]
        super().__init__(arm)
        self.calls = 0

    def pick_and_place(self, pick, drop, params):  # type: ignore[no-untyped-def]
        self.calls += 1
        if self.calls == 2:
            self.arm.drop_link()
        super().pick_and_place(pick, drop, params)


def test_headless_a_lost_link_is_retried_until_the_arm_is_back(parts, config, monkeypatch):
    """sorter-job has nobody to press Resume: it tries to reconnect by itself."""
    from sorter_gui.cell import job_cli

    monkeypatch.setattr(job_cli, "ARM_RETRY_S", 0.2)
    _open(parts)
    try:
        arm = LinkDownBeforeSecondPick(parts.arm)
        events = Watcher()
        job = SortJob(
            parts.job_settings(),
            capture=direct_capture(parts.camera),
            detect=parts.detector.detect,
            plan_fn=plan_function(parts.config.planner),
            arm=arm,
            listener=events,
        )
        summary = job_cli.run_interruptibly(job, parts.arm)
    finally:
        parts.arm.close()
        parts.camera.close()
    assert any(s is JobState.PAUSED and "arm link fault" in r for s, r in events.reasons)
    assert summary["state"] == "done" and summary["reason"] == "table clear", summary
    assert parts.world.parts == ()
