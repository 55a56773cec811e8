"""A camera bumped mid-job, as the operator sees it: the job pauses with the measured shift in
the status bar and an Accept shift button; pressed, the job goes on and clears the table with
no grasp astray."""

from __future__ import annotations

import pytest
from PySide6.QtCore import Qt

from sorter_gui.cell.job import JobState
from sorter_gui.sim.cell_config import job_budget_s, sim_config


def ms(seconds: float) -> int:
    return int(seconds * 1000)


@pytest.fixture
def cell_config(tmp_path):  # type: ignore[no-untyped-def]
    # the kind table plus the bump: a grasp astray is the bump's (as in cell/test_job_drift.py)
    config = sim_config(tmp_path / "jobs.sqlite", parts=4, time_scale=0.1, seed=1, table="apart")
    bump = {"bump_px": 25.0, "bump_at_pick": 1}
    return config.model_copy(update={"sim": config.sim.model_copy(update=bump)})


def test_accept_shift_goes_on_with_the_mapping_corrected(qtbot, window, services, cell_config):
    panel = window.job_panel
    world = services.parts.world
    budget = ms(job_budget_s(services.parts.arm, cell_config, len(world.parts)))
    qtbot.waitUntil(lambda: window.view.frames_shown > 0, timeout=15_000)
    assert not panel.accept_shift_button.isVisible()
    qtbot.mouseClick(panel.start_button, Qt.MouseButton.LeftButton)
    qtbot.waitUntil(lambda: panel.accept_shift_button.isVisible(), timeout=budget)
    assert services.job.state is JobState.PAUSED and services.job.drift_pending
    message = window.statusBar().currentMessage()
    assert message.startswith("job paused: camera moved 2") and "accept the shift" in message
    astray_before = world.sim_truth()["grasps"]["astray"]
    with qtbot.waitSignal(services.job.finished, timeout=budget) as blocker:
        qtbot.mouseClick(panel.accept_shift_button, Qt.MouseButton.LeftButton)
    summary = blocker.args[0]
    assert summary["state"] == "done" and summary["reason"] == "table clear", summary
    assert world.sim_truth()["grasps"]["astray"] == astray_before == 0
    assert summary["drift"]["events"][-1]["action"] == "accepted by operator: mapping corrected"
    assert not panel.accept_shift_button.isVisible()
