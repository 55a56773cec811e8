"""The operator window on the simulated cell, driven as an operator would (button clicks)."""

from __future__ import annotations

import logging

import pytest
from PySide6.QtCore import Qt
from PySide6.QtWidgets import QDialog
from support import unlisted_parts

from sorter_gui.cell.job import JobState
from sorter_gui.config import load_app_config
from sorter_gui.sim.cell_config import job_budget_s, pick_seconds
from sorter_gui.widgets.needs_operator import left_line
from sorter_gui.widgets.plan_panel import REFERENCE_RUNS


def ms(seconds: float) -> int:
    return int(seconds * 1000)


def frame_timeout(config) -> int:
    return ms(30 / config.camera.fps + 10)  # 30 frame periods, plus start-up on a busy machine


def test_window_shows_frames_and_live_overlays(qtbot, window, services, cell_config):
    view = window.view
    qtbot.waitUntil(lambda: view.frames_shown >= 5, timeout=frame_timeout(cell_config))
    assert view.pixmap_item.pixmap().width() == 640
    assert view.pixmap_item.scale() == pytest.approx(services.parts.camera.width / 640)
    qtbot.waitUntil(
        lambda: len(view.detection_layer.detections) >= cell_config.sim.parts, timeout=15_000
    )
    assert set(view.plan_layer.bins) == {"stabilivolt", "drcode", "inductance"}
    qtbot.waitUntil(lambda: "fps" in window.status_labels["camera"].text(), timeout=2000)
    image = window.grab().toImage()
    assert image.width() > 0 and not image.isNull()


@pytest.mark.parametrize("table", ["apart"])  # the kind table: every part done at the first go
def test_full_job_empties_the_table(qtbot, window, services, cell_config):
    arm = services.parts.arm
    n = len(services.parts.world.parts)
    qtbot.waitUntil(lambda: window.view.frames_shown > 0, timeout=frame_timeout(cell_config))
    with qtbot.waitSignal(
        services.job.finished, timeout=ms(job_budget_s(arm, cell_config, n))
    ) as blocker:
        qtbot.mouseClick(window.job_panel.start_button, Qt.MouseButton.LeftButton)
    summary = blocker.args[0]
    assert summary["state"] == "done" and summary["parts_left"] == 0
    assert services.parts.world.parts == ()
    n = summary["parts_found"]  # >= the parts on the table: a part may be seen twice
    table = window.plan_panel.table
    assert table.rowCount() == n
    assert {table.item(r, 5).text() for r in range(n)} == {"done"}
    assert len(window.view.plan_layer.picks) == n
    assert window.job_panel.progress.value() == n
    assert window.plan_panel.plot.runs  # the job's GA run was plotted
    assert window.job_panel.start_button.isEnabled()
    assert services.records is not None
    assert services.records.job(summary["job_id"])["state"] == "done"


def test_a_job_on_the_hostile_table_ends_done_or_shows_each_part_left(
    qtbot, window, services, cell_config
):
    """The simulated cell's default table (touching parts, heaps, strangers, drifting light,
    jaws that take room), from the Start button: the job ends done or needs an operator, whose
    dialog lists each part left; every catalogue part the sim still has is among them or the
    obstacles (strangers binned and wrong bins are the hostile benchmark's figures, not yet
    guarantees)."""
    world = services.parts.world
    assert cell_config.sim.table == "hostile" and world.jaws is not None
    qtbot.waitUntil(lambda: window.view.frames_shown > 0, timeout=frame_timeout(cell_config))
    budget = ms(job_budget_s(services.parts.arm, cell_config, len(world.parts)))
    with qtbot.waitSignal(services.job.finished, timeout=budget) as blocker:
        qtbot.mouseClick(window.job_panel.start_button, Qt.MouseButton.LeftButton)
    summary = blocker.args[0]
    truth = world.sim_truth()
    assert summary["state"] in ("done", "needs operator"), summary
    left = summary.get("left", [])
    assert unlisted_parts(world, summary) == [], (left, summary["obstacles"])
    if summary["state"] == "needs operator":
        qtbot.waitUntil(lambda: hasattr(window, "needs_operator_dialog"), timeout=5000)
        dialog = window.needs_operator_dialog
        shown = [dialog.list.item(i).text() for i in range(dialog.list.count())]
        assert shown == [left_line(e) for e in left] and shown
        dialog.close()
    else:
        assert truth["sorted"] == truth["catalogue_parts"]
    assert window.job_panel.start_button.isEnabled()
    assert services.records.job(summary["job_id"])["state"] == summary["state"]


def _start_and_wait_for_picking(qtbot, window, services, cell_config):
    qtbot.waitUntil(lambda: window.view.frames_shown > 0, timeout=frame_timeout(cell_config))
    qtbot.mouseClick(window.job_panel.start_button, Qt.MouseButton.LeftButton)
    qtbot.waitUntil(
        lambda: services.job.state == JobState.PICKING,
        timeout=ms(job_budget_s(services.parts.arm, cell_config, 0)),
    )


@pytest.mark.parametrize("table", ["apart"])  # resumed, the job clears the table
def test_pause_and_resume_mid_job(qtbot, window, services, cell_config):
    arm = services.parts.arm
    world = services.parts.world
    n = len(world.parts)
    _start_and_wait_for_picking(qtbot, window, services, cell_config)
    qtbot.mouseClick(window.job_panel.pause_button, Qt.MouseButton.LeftButton)
    assert window.job_panel.pause_button.text() == "Resume"
    qtbot.waitUntil(
        lambda: services.job.state == JobState.PAUSED,
        timeout=ms(2 * pick_seconds(arm, cell_config) + 5),
    )
    left = len(world.parts)
    assert 0 < left <= n  # paused with parts still on the table
    # the pick under way finished: nothing hangs in the gripper, every part gone is in a bin
    assert world.held is None
    assert sum(world.bin_counts.values()) == n - left
    moves = arm.moves
    qtbot.wait(ms(2 * pick_seconds(arm, cell_config)))  # two picks' time: nothing moves
    assert len(world.parts) == left and arm.moves == moves
    assert window.job_panel.state_label.text() == "paused"
    with qtbot.waitSignal(services.job.finished, timeout=ms(job_budget_s(arm, cell_config, n))):
        qtbot.mouseClick(window.job_panel.pause_button, Qt.MouseButton.LeftButton)
    assert services.job.summary["state"] == "done"
    assert world.parts == ()


def test_estop_mid_job(qtbot, window, services, cell_config):
    arm = services.parts.arm
    _start_and_wait_for_picking(qtbot, window, services, cell_config)
    qtbot.waitUntil(lambda: arm.moves > 0, timeout=5000)
    with qtbot.waitSignal(services.job.finished, timeout=ms(pick_seconds(arm, cell_config) + 5)):
        qtbot.mouseClick(window.job_panel.estop_button, Qt.MouseButton.LeftButton)
    assert services.job.summary["state"] == "stopped"
    assert services.job.summary["reason"] == "emergency stop"
    assert services.arm.estopped
    assert world_left(services) > 0
    window.update_status()
    assert "E-STOP" in window.status_labels["arm"].text()
    # a new job is refused until the operator resets the e-stop
    assert services.job.start() is False
    window.tabs.setCurrentWidget(window.arm_panel)
    assert window.arm_panel.reset_estop_button.isEnabled()
    qtbot.mouseClick(window.arm_panel.reset_estop_button, Qt.MouseButton.LeftButton)
    assert not services.arm.estopped


def world_left(services) -> int:
    return len(services.parts.world.parts)


@pytest.mark.parametrize("table", ["apart"])  # the first round holds every part (none deferred)
def test_the_gas_run_again_on_the_shown_round(qtbot, window, services, cell_config):
    n = len(services.parts.world.parts)
    qtbot.waitUntil(lambda: window.view.frames_shown > 0, timeout=frame_timeout(cell_config))
    assert not window.plan_panel.compare_button.isEnabled()  # nothing planned yet
    services.job.start()
    qtbot.waitUntil(lambda: window.last_problem is not None, timeout=20_000)
    services.job.stop()
    qtbot.waitUntil(
        lambda: not services.job.running,
        timeout=ms(job_budget_s(services.parts.arm, cell_config, 1)),
    )
    plot = window.plan_panel.plot
    paper, seeded = REFERENCE_RUNS["ga"], REFERENCE_RUNS["ga-nn"]
    qtbot.waitUntil(lambda: window.plan_panel.compare_button.isEnabled(), timeout=30_000)
    first = list(plot.runs[paper]["best"])
    with qtbot.waitSignal(services.planner.all_done, timeout=60_000):
        qtbot.mouseClick(window.plan_panel.compare_button, Qt.MouseButton.LeftButton)
    qtbot.waitUntil(
        lambda: plot.curve_points(paper) > 1 and plot.curve_points(seeded) > 1,
        timeout=2000,
    )
    assert len(window.last_problem.items) >= n
    assert len(plot.runs[paper]["best"]) == plot.curve_points(paper)
    assert plot.runs[paper]["best"] == first  # the same seeded run again, not appended to


def test_bad_settings_are_refused_good_ones_saved(qtbot, window, services, tmp_path):
    dialog = window.open_settings()
    dialog.set_value("arm", "speed_mm_s", "-5")
    dialog.set_value("detector", "kind", "classic")
    dialog.save()
    assert dialog.isVisible()
    assert "arm.speed_mm_s" in dialog.error_label.text()
    assert not (tmp_path / "cell.toml").exists()
    dialog.set_value("arm", "speed_mm_s", "150")
    dialog.set_value("bins.drcode", "x_mm", "900")
    dialog.set_value("bins.drcode", "y_mm", "0")
    dialog.save()
    assert "bins.drcode" in dialog.error_label.text() and "reach" in dialog.error_label.text()
    dialog.set_value("bins.drcode", "x_mm", "")
    dialog.set_value("bins.drcode", "y_mm", "")
    dialog.set_value("planner", "generations", "abc")
    dialog.save()
    assert "planner.generations" in dialog.error_label.text()
    dialog.set_value("planner", "generations", "120")
    dialog.save()
    assert not dialog.isVisible()
    saved = load_app_config(tmp_path / "cell.toml")
    assert saved.arm.speed_mm_s == 150 and saved.planner.generations == 120
    assert services.planner.config.generations == 120  # planner settings apply at once
    assert saved == services.parts.config  # the next start runs what runs now


@pytest.mark.parametrize("table", ["apart"])  # the next job ends done with the settings saved
def test_saved_settings_drive_the_running_cell_and_the_next_jobs_record(
    qtbot, window, services, cell_config, tmp_path
):
    arm = services.parts.arm
    n = len(services.parts.world.parts)
    dialog = window.open_settings()
    dialog.set_value("planner", "generations", "50")
    dialog.set_value("arm", "approach_z_mm", "-25")
    dialog.set_value("arm", "speed_mm_s", "180")
    dialog.set_value("job", "max_retries", "1")
    dialog.set_value("job", "records", "other.sqlite")  # relative: to the config file's folder
    dialog.save()
    assert not dialog.isVisible(), dialog.error_label.text()
    text = (tmp_path / "cell.toml").read_text()
    assert 'records = "other.sqlite"' in text  # saved as typed, not made absolute
    # the running cell, at once
    assert services.job.settings.approach_z_mm == -25 and services.job.settings.max_retries == 1
    assert services.records is not None and services.records.path == tmp_path / "other.sqlite"
    assert services.planner.config.generations == 50
    qtbot.waitUntil(lambda: arm.speed_mm_s == 180, timeout=5000)
    # the next job runs with them and its record holds them
    qtbot.waitUntil(lambda: window.view.frames_shown > 0, timeout=frame_timeout(cell_config))
    budget = job_budget_s(arm, services.parts.config, n)
    with qtbot.waitSignal(services.job.finished, timeout=ms(budget)) as blocker:
        qtbot.mouseClick(window.job_panel.start_button, Qt.MouseButton.LeftButton)
    summary = blocker.args[0]
    assert summary["state"] == "done" and summary["parts_left"] == 0
    assert (tmp_path / "other.sqlite").is_file()
    record = services.records.job(summary["job_id"])
    assert record["config"]["planner"]["generations"] == 50
    assert record["config"]["arm"]["approach_z_mm"] == -25
    assert record["config"]["job"]["max_retries"] == 1
    assert load_app_config(tmp_path / "cell.toml") == services.parts.config


def test_saved_bins_move_at_once(qtbot, window, services):
    dialog = window.open_settings()
    dialog.set_value("bins.drcode", "x_mm", "60")
    dialog.set_value("bins.drcode", "y_mm", "240")
    dialog.save()
    assert not dialog.isVisible(), dialog.error_label.text()
    assert services.job.settings.bins["drcode"] == (60.0, 240.0, -20.0)
    assert services.parts.bins["drcode"] == (60.0, 240.0, -20.0)
    assert services.job.settings.config_snapshot["bins"]["drcode"]["x_mm"] == 60.0


def test_arm_panel_is_monitor_only_until_enabled(qtbot, window, services, cell_config):
    panel = window.arm_panel
    arm = services.parts.arm
    window.tabs.setCurrentWidget(panel)
    qtbot.waitUntil(
        lambda: services.arm.connected and services.arm.last_pose is not None, timeout=5000
    )
    qtbot.waitUntil(lambda: "x " in panel.pose_label.text(), timeout=5000)
    assert not panel.control_box.isEnabled()
    assert panel.port.currentText() == "sim"
    panel.enable.setChecked(True)
    assert panel.control_box.isEnabled()
    y0 = arm.pose().y
    panel.step.setValue(10.0)
    qtbot.mouseClick(panel.jog_buttons["y+"], Qt.MouseButton.LeftButton)
    jog_ms = ms(arm.motion_time(arm.pose(), arm.pose()) + 5)
    qtbot.waitUntil(lambda: arm.pose().y == pytest.approx(y0 + 10.0), timeout=jog_ms)
    qtbot.waitUntil(lambda: panel.pose_label.text().split()[3] == f"{y0 + 10:.1f}", timeout=5000)
    arm.raise_alarm(0x11)
    qtbot.waitUntil(lambda: panel.alarm_label.text() == "0x11", timeout=5000)
    qtbot.mouseClick(panel.clear_button, Qt.MouseButton.LeftButton)
    qtbot.waitUntil(lambda: panel.alarm_label.text() == "none", timeout=5000)
    panel.enable.setChecked(False)
    assert not panel.control_box.isEnabled()


def test_zoom_and_fit(qtbot, window, cell_config):
    view = window.view
    qtbot.waitUntil(lambda: view.frames_shown > 0, timeout=frame_timeout(cell_config))
    fitted = view.transform().m11()
    view.zoom(2.0)
    assert view.transform().m11() == pytest.approx(2 * fitted)
    view.fit()
    assert view.transform().m11() == pytest.approx(fitted)


def test_arm_pose_is_live_during_a_pick(qtbot, window, services, cell_config):
    events: list[tuple[str, object]] = []
    services.arm.pose_changed.connect(lambda p: events.append(("pose", (p.x, p.y, p.z))))
    services.job.pick_changed.connect(lambda o: events.append(("pick", o.status)))
    arm = services.parts.arm
    _start_and_wait_for_picking(qtbot, window, services, cell_config)
    qtbot.waitUntil(
        lambda: ("pick", "picked") in events, timeout=ms(pick_seconds(arm, cell_config) + 5)
    )
    services.job.stop()
    qtbot.waitUntil(
        lambda: not services.job.running, timeout=ms(2 * pick_seconds(arm, cell_config) + 5)
    )
    first = events.index(("pick", "picking"))
    done = events.index(("pick", "picked"))
    during = {pose for kind, pose in events[first:done] if kind == "pose"}
    # one pick-and-place is one call in the arm thread; the poses still came while it ran
    assert len(during) >= 5


def test_start_is_refused_without_the_arm(qtbot, window, services, cell_config, caplog):
    qtbot.waitUntil(lambda: window.view.frames_shown > 0, timeout=frame_timeout(cell_config))
    qtbot.waitUntil(lambda: services.arm.connected, timeout=5000)
    window.tabs.setCurrentWidget(window.arm_panel)
    qtbot.mouseClick(window.arm_panel.disconnect_button, Qt.MouseButton.LeftButton)
    qtbot.waitUntil(lambda: not services.arm.connected, timeout=5000)
    job_log = logging.getLogger("sorter_gui.cell.job_service")
    with caplog.at_level(logging.ERROR, logger=job_log.name):
        qtbot.mouseClick(window.job_panel.start_button, Qt.MouseButton.LeftButton)
    assert not services.job.running
    assert services.job.last_error == "the arm is not connected"
    assert "cannot start: the arm is not connected" in caplog.text, (
        f"logger disabled={job_log.disabled} propagate={job_log.propagate} "
        f"root level={logging.getLogger().level} disable={logging.root.manager.disable}"
    )
    assert window.log_panel.toPlainText().count("the arm is not connected") == 1
    with qtbot.waitSignal(services.arm.connected_changed, timeout=5000):
        qtbot.mouseClick(window.arm_panel.connect_button, Qt.MouseButton.LeftButton)
    assert services.arm.connected


def test_no_dialog_blocks_the_estop(qtbot, window, services, qapp):
    """Settings and calibration open beside the window: E-STOP still takes clicks."""
    settings = window.open_settings()
    window.open_calibration()
    qapp.processEvents()
    assert settings.isVisible() and qapp.activeModalWidget() is None
    qtbot.mouseClick(window.job_panel.estop_button, Qt.MouseButton.LeftButton)
    qtbot.waitUntil(lambda: services.arm.estopped, timeout=5000)
    settings.reject()
    for dialog in window.findChildren(QDialog):
        dialog.reject()
