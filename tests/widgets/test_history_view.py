"""Job history, resume and faults in the operator window, on the simulated cell, offscreen."""

from __future__ import annotations

import csv
import json
import sqlite3
import subprocess
import sys

import pytest
from PySide6.QtCore import QCoreApplication, QEvent, Qt
from PySide6.QtGui import QImage
from support import UnpluggableCamera, records_locked

from sorter_gui.cell.backends import build_cell
from sorter_gui.cell.job import JobState
from sorter_gui.cell.records_owner import owner_of_this_process
from sorter_gui.cell.services import make_services
from sorter_gui.sim.cell_config import job_budget_s, pick_seconds
from sorter_gui.widgets.history_view import HistoryView
from sorter_gui.widgets.main_window import MainWindow
from sorter_gui.widgets.resume_prompt import ResumePrompt
from sorter_gui.widgets.style import category_color


@pytest.fixture
def table() -> str:
    """The kind table: the records, resumes and faults here are of jobs that clear it."""
    return "apart"


def ms(seconds: float) -> int:
    return int(seconds * 1000)


def run_job(qtbot, window, services, cell_config) -> dict:
    arm = services.parts.arm
    n = len(services.parts.world.parts)
    qtbot.waitUntil(lambda: window.view.frames_shown > 0, timeout=30_000)
    with qtbot.waitSignal(
        services.job.finished, timeout=ms(job_budget_s(arm, cell_config, n))
    ) as blocker:
        qtbot.mouseClick(window.job_panel.start_button, Qt.MouseButton.LeftButton)
    return blocker.args[0]


def picked_events(services) -> list:
    seen: list = []
    services.job.pick_changed.connect(
        lambda o: seen.append(o.status) if o.status == "picked" else None
    )
    return seen


def test_the_history_view_shows_picks_and_the_frame_with_overlays(
    qtbot, window, services, cell_config, tmp_path
):
    summary = run_job(qtbot, window, services, cell_config)
    assert summary["state"] == "done"
    n = summary["parts_found"]
    window.history_action.trigger()
    views = [w for w in window.findChildren(HistoryView)]
    assert len(views) == 1
    view = views[0]
    assert view.jobs_table.rowCount() == 1 and view.job_id == summary["job_id"]
    assert view.jobs_table.item(0, 1).text() == "done"
    assert view.jobs_table.item(0, 5).text() == f"{n} done"
    assert view.picks_table.rowCount() == n
    assert {view.picks_table.item(r, 9).text() for r in range(n)} == {"done"}
    # the round's frame, as recorded, with the detection boxes drawn over it
    assert view.round_box.count() == 2  # the first frame and the verification
    camera = services.parts.camera
    assert (view.frame_image.width(), view.frame_image.height()) == (camera.width, camera.height)
    det = view.rounds[0].detections[0]
    x0, y0 = int(det["box"][0]), int(det["box"][1])
    edge = view.frame_image.pixelColor(x0, (y0 + int(det["box"][3])) // 2)
    colour = category_color(det["category"])
    assert abs(edge.red() - colour.red()) + abs(edge.green() - colour.green()) < 60
    raw = QImage.fromData(services.records.round_image(view.job_id, 0, 0))
    assert raw.pixelColor(x0, (y0 + int(det["box"][3])) // 2) != edge  # drawn, not the photo
    # selecting a pick shows the frame its round was planned from
    view.round_box.setCurrentIndex(1)
    view.picks_table.selectRow(0)
    assert view.round_box.currentIndex() == 0
    # CSV export
    out = view.export_csv(tmp_path / "picks.csv")
    rows = list(csv.DictReader(out.open()))
    assert len(rows) == n and {r["status"] for r in rows} == {"done"}
    assert {r["category"] for r in rows} <= {"stabilivolt", "drcode", "inductance"}
    view.close()


def _as_if_killed(path, job_id) -> None:
    """What a kill -9 leaves: the job row running, owned by a process that is gone."""
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    owner = json.dumps(dict(owner_of_this_process(), pid=proc.pid, program="sorter-gui"))
    with sqlite3.connect(path) as conn:
        conn.execute(
            "UPDATE jobs SET state = 'running', owner = ?, finished_at = NULL WHERE id = ?",
            (owner, job_id),
        )


def test_an_interrupted_job_is_offered_for_resume_and_finishes_without_double_picks(
    qtbot, window, services, cell_config
):
    arm = services.parts.arm
    world = services.parts.world
    n = len(world.parts)
    picked = picked_events(services)
    qtbot.waitUntil(lambda: window.view.frames_shown > 0, timeout=30_000)
    qtbot.mouseClick(window.job_panel.start_button, Qt.MouseButton.LeftButton)
    qtbot.waitUntil(lambda: len(picked) >= 2, timeout=ms(job_budget_s(arm, cell_config, 2)))
    with qtbot.waitSignal(services.job.finished, timeout=ms(pick_seconds(arm, cell_config) + 10)):
        services.job.stop()
    first = services.job.summary["job_id"]
    moved = sum(world.bin_counts.values())
    assert 2 <= moved < n
    _as_if_killed(cell_config.job.records, first)
    prompt = ResumePrompt(services.job, window)
    box = prompt.offer()
    assert box is not None and f"Job {first} was interrupted" in box.text()
    assert services.records.job(first)["state"] == "interrupted"
    with qtbot.waitSignal(services.job.finished, timeout=ms(job_budget_s(arm, cell_config, n))):
        box.button(box.StandardButton.Yes).click()
    summary = services.job.summary
    assert summary["job_id"] == first and summary["session"] == 1
    assert summary["state"] == "done" and summary["settled"] == {"done": moved}
    assert world.parts == () and sum(world.bin_counts.values()) == n
    statuses = [p.status for p in services.records.picks(first)]
    assert statuses.count("done") == n and set(statuses) <= {"done", "aborted"}
    assert ResumePrompt(services.job, window).offer() is None  # nothing left to resume
    prompt.stop()


def test_a_detector_error_faults_the_job_and_the_window_stays_live(
    qtbot, window, services, cell_config
):
    class Broken:
        def detect(self, image):
            raise RuntimeError("the model ran out of memory")

    services.detector.detector = Broken()  # the job's detections (the live ones go on)
    summary = run_job(qtbot, window, services, cell_config)
    assert summary["state"] == "faulted" and "ran out of memory" in summary["reason"]
    assert window.job_panel.state_label.text() == "faulted"
    assert "ran out of memory" in window.statusBar().currentMessage()
    assert window.job_panel.start_button.isEnabled()
    shown = window.view.frames_shown
    qtbot.waitUntil(lambda: window.view.frames_shown > shown + 3, timeout=10_000)  # still live
    assert services.records.job(summary["job_id"])["state"] == "faulted"


def test_a_locked_database_pauses_the_window_job_with_the_reason_then_it_finishes(
    qtbot, window, services, cell_config
):
    arm = services.parts.arm
    n = len(services.parts.world.parts)
    picked = picked_events(services)
    qtbot.waitUntil(lambda: window.view.frames_shown > 0, timeout=30_000)
    qtbot.mouseClick(window.job_panel.start_button, Qt.MouseButton.LeftButton)
    qtbot.waitUntil(lambda: len(picked) >= 1, timeout=ms(job_budget_s(arm, cell_config, 1)))
    with records_locked(cell_config.job.records):
        qtbot.waitUntil(
            lambda: services.job.state == JobState.PAUSED,
            timeout=ms(2 * pick_seconds(arm, cell_config) + 15),
        )
        assert "records:" in services.job.reason and "locked" in services.job.reason
        assert "job paused: records:" in window.statusBar().currentMessage()
    with qtbot.waitSignal(services.job.finished, timeout=ms(job_budget_s(arm, cell_config, n))):
        pass
    assert services.job.summary["state"] == "done"
    assert [p.status for p in services.records.picks(services.job.summary["job_id"])] == [
        "done"
    ] * services.job.summary["parts_found"]


@pytest.fixture
def unpluggable(cell_config, tmp_path):
    parts = build_cell(cell_config)
    parts.camera = UnpluggableCamera(parts.camera)
    services = make_services(parts, tmp_path / "cell.toml", preview_width=640)
    services.job.capture_timeout_s = 1.0
    window = MainWindow(services)
    window.show()
    services.start()
    yield window, services
    window.close()
    services.shutdown()
    window.deleteLater()
    QCoreApplication.sendPostedEvents(None, QEvent.Type.DeferredDelete)
    vars(window).clear()


def test_the_camera_unplugged_mid_job_pauses_the_job_until_it_is_back(
    qtbot, unpluggable, cell_config
):
    window, services = unpluggable
    arm = services.parts.arm
    n = len(services.parts.world.parts)
    errors: list[str] = []
    services.camera.error.connect(errors.append)
    picked = picked_events(services)
    qtbot.waitUntil(lambda: window.view.frames_shown > 0, timeout=30_000)
    qtbot.mouseClick(window.job_panel.start_button, Qt.MouseButton.LeftButton)
    qtbot.waitUntil(lambda: len(picked) >= 1, timeout=ms(job_budget_s(arm, cell_config, 1)))
    services.parts.camera.unplug(n * pick_seconds(arm, cell_config) + 3.0)
    qtbot.waitUntil(
        lambda: services.job.state == JobState.PAUSED,
        timeout=ms(job_budget_s(arm, cell_config, n)),
    )
    assert services.job.reason.startswith("camera:")
    assert errors and "unplugged" in errors[0]  # the camera service said so too
    with qtbot.waitSignal(services.job.finished, timeout=ms(job_budget_s(arm, cell_config, n))):
        pass
    summary = services.job.summary
    assert summary["state"] == "done" and summary["reason"] == "table clear"
    assert services.parts.world.parts == ()
