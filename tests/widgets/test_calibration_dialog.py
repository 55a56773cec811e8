"""The calibration dialog on the simulated cell, headless: grid visit with automatic marker
detection, clicked points, residuals, test mode, save/load, use for sorting."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from PySide6.QtCore import Qt
from PySide6.QtWidgets import QApplication

from sorter_gui.calibration.lens import LensModel, save_lens
from sorter_gui.calibration.store import CameraIdentity, load_calibration
from sorter_gui.cell.calibration_session import CalibrationSession
from sorter_gui.domain.arm import Pose
from sorter_gui.widgets.calibration_dialog import ARROW_GAIN, CalibrationDialog


def ms(seconds: float) -> int:
    return int(seconds * 1000)


def frame_s(config) -> float:
    return 1.0 / config.camera.fps


def grid_budget_s(session: CalibrationSession, arm, config) -> float:
    """The simulated arm's own time for the grid's jumps, two frame periods per point for the
    fresh frame, and slack for detection and start-up on a loaded machine."""
    targets = session.grid_targets(3, 3)
    start = Pose(200.0, -150.0, 30.0, 0.0)
    moves = sum(arm.motion_time(a, b) for a, b in zip([start, *targets[:-1]], targets, strict=True))
    return moves + len(targets) * 3 * frame_s(config) + 20.0


def whole_view_rms_mm(fitted, true, w: int, h: int) -> float:
    uu, vv = np.meshgrid(np.linspace(0, w, 21), np.linspace(0, h, 17))
    px = np.column_stack([uu.ravel(), vv.ravel()])
    err = np.linalg.norm(fitted.pixel_to_table(px) - true.pixel_to_table(px), axis=1)
    return math.sqrt(float(np.mean(err**2)))


@pytest.fixture
def dialog(qtbot, services, cell_config):
    services.start()
    services.arm.set_control_enabled(True)
    qtbot.waitUntil(lambda: services.arm.connected, timeout=ms(10 * frame_s(cell_config) + 5))
    d = CalibrationDialog(services)
    d.resize(1100, 700)
    d.show()
    qtbot.waitUntil(lambda: d.view.frames_shown > 0, timeout=ms(30 * frame_s(cell_config) + 10))
    yield d
    d.close()
    d.deleteLater()


def click_pixel(qtbot, d: CalibrationDialog, u: float, v: float) -> None:
    QApplication.processEvents()  # pending layout changes could still move the view
    pos = d.view.viewport_point(u, v)
    qtbot.mouseClick(d.view.viewport(), Qt.MouseButton.LeftButton, pos=pos)


def test_whole_workflow_on_the_simulated_cell(qtbot, dialog, services, cell_config, tmp_path):
    d, session = dialog, dialog.session
    camera, arm = services.parts.camera, services.parts.arm
    true = camera.mapping()
    assert session.marker_radius_px == pytest.approx(37.8, abs=0.5)

    # 1. Visit a 3 x 3 grid; the marker is found in every frame.
    with qtbot.waitSignal(
        session.fit_changed, timeout=ms(grid_budget_s(session, arm, cell_config))
    ):
        qtbot.mouseClick(d.grid_button, Qt.MouseButton.LeftButton)
    qtbot.waitUntil(lambda: len(session.points) == 9 and not session.busy, timeout=ms(60))
    qtbot.waitUntil(lambda: session.fit is not None and len(session.fit.pixels) == 9, timeout=5000)
    fit = session.fit
    assert {p.source for p in session.points} == {"marker"}
    assert not fit.outliers.any()
    assert fit.rms_mm < 0.2
    assert whole_view_rms_mm(fit.mapping, true, camera.width, camera.height) <= 0.5
    assert d.table.rowCount() == 9
    assert float(d.table.item(0, 6).text()) == pytest.approx(fit.residuals_mm[0], abs=1e-3)
    assert "held-out RMS" in d.summary.text()
    layer = d.view.calibration_layer
    assert len(layer.arrows) == 9  # residual arrows on the image
    start, tip, _ = layer.arrows[0]
    predicted = fit.mapping.table_to_pixel(fit.arm[:1])[0]
    assert tip.x() == pytest.approx(start.x() + ARROW_GAIN * (predicted[0] - start.x()))
    assert layer.marker is not None

    # 2. A clicked point pairs the clicked pixel with where the arm is now; not twice in one place.
    pose = arm.pose()
    with qtbot.waitSignal(session.error, timeout=ms(10)):
        click_pixel(qtbot, d, *true.table_to_pixel([[pose.x, pose.y]])[0])
    assert "the arm is where point 9 was" in d.last_error and len(session.points) == 9
    pose = Pose(240.0, 30.0, -45.0, 0.0)
    services.arm.call(lambda a: a.move_to(pose), "move").result(
        arm.motion_time(arm.pose(), pose) + 10
    )
    u, v = true.table_to_pixel([[pose.x, pose.y]])[0]
    with qtbot.waitSignal(session.points_changed, timeout=ms(10)):
        click_pixel(qtbot, d, u, v)
    assert len(session.points) == 10
    clicked = session.points[-1]
    assert clicked.source == "click"
    assert math.dist(clicked.pixel, (u, v)) < 3.0  # one screen pixel of the scaled view
    assert clicked.arm == pytest.approx((pose.x, pose.y))
    # A click beside the tool tip is flagged as an outlier, in the table and on the image.
    pose = Pose(200.0, -40.0, -45.0, 0.0)
    services.arm.call(lambda a: a.move_to(pose), "move").result(
        arm.motion_time(arm.pose(), pose) + 10
    )
    u, v = true.table_to_pixel([[pose.x, pose.y]])[0]
    with qtbot.waitSignal(session.fit_changed, timeout=ms(10)):
        click_pixel(qtbot, d, u + 60, v)
    qtbot.waitUntil(lambda: session.fit is not None and len(session.fit.pixels) == 11, timeout=5000)
    assert session.fit.outliers.tolist() == [False] * 10 + [True]
    assert d.table.item(10, 8).text() == "outlier" and "1 outlier" in d.summary.text()
    assert layer.arrows[10][2] is True
    for row in (10, 9):
        d.table.selectRow(row)
        with qtbot.waitSignal(session.points_changed, timeout=2000):
            qtbot.mouseClick(d.remove_button, Qt.MouseButton.LeftButton)
    assert len(session.points) == 9

    # 3. Test mode: a click moves the arm above the clicked pixel; the camera checks it.
    qtbot.waitUntil(lambda: session.fit is not None and len(session.fit.pixels) == 9, timeout=5000)
    d.test_mode.setChecked(True)
    target_px = (700.0, 420.0)
    expected = true.pixel_to_table([target_px])[0]
    budget = arm.motion_time(arm.pose(), Pose(*expected, -20.0, 0.0)) + 3 * frame_s(cell_config)
    with qtbot.waitSignal(session.test_done, timeout=ms(budget + 20)) as blocker:
        click_pixel(qtbot, d, *target_px)
    result = blocker.args[0]
    assert math.dist((result.target.x, result.target.y), expected) < 1.5  # view pixel ≈ 0.3 mm
    assert math.dist((arm.pose().x, arm.pose().y), (result.target.x, result.target.y)) < 1e-6
    assert result.error_px is not None and result.error_px < 3.0
    assert "test: marker seen" in d.status.text()
    assert len(session.points) == 9  # test clicks add nothing

    # 4. Save, check with the library, clear, load back.
    path = tmp_path / "cal.json"
    assert d.save_to(path)
    cal = load_calibration(path, camera=session.camera_identity, arm=session.arm_identity)
    assert cal.camera.width == camera.width and cal.arm.name == arm.name
    assert cal.fit.rms_mm == pytest.approx(session.fit.rms_mm, abs=1e-6)
    d.clear_button.click()
    qtbot.waitUntil(lambda: session.fit is None, timeout=2000)
    assert "needs at least 4" in d.summary.text()
    assert not d.save_button.isEnabled()
    assert d.load_from(path)
    assert len(session.points) == 9 and session.fit is not None
    assert d.table.item(0, 1).text() == "file"

    # 5. A damaged file is refused with a message naming it; the loaded points stay.
    doc = json.loads(path.read_text())
    doc["model"]["pixel_to_table"] = [[1, 0], [0, 1]]
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(doc))
    assert not d.load_from(bad)
    assert "bad.json" in d.last_error and "model.pixel_to_table" in d.last_error
    assert len(session.points) == 9

    # 6. Use for sorting: the sorting job gets the new mapping.
    qtbot.mouseClick(d.use_button, Qt.MouseButton.LeftButton)
    assert services.job.settings.mapping is session.fit.mapping
    assert services.parts.mapping is session.fit.mapping

    d.close()
    assert not session.running
    assert services.parts.world.tool_marker_visible is False


def test_capture_lens_and_refusals(qtbot, dialog, services, cell_config, tmp_path):
    d, session = dialog, dialog.session
    arm = services.parts.arm
    # Capture at the current pose (the arm starts beside the view: no marker in sight).
    with qtbot.waitSignal(session.message, timeout=ms(3 * frame_s(cell_config) + 10)):
        qtbot.mouseClick(d.capture_button, Qt.MouseButton.LeftButton)
    assert "no marker visible" in d.status.text()
    assert session.points == []
    # the message comes before the worker's "not busy": the capture button is enabled after it
    qtbot.waitUntil(lambda: not session.busy and d.capture_button.isEnabled(), timeout=5000)
    # Move into view and capture.
    target = Pose(220.0, 10.0, -45.0, 0.0)
    services.arm.call(lambda a: a.move_to(target), "move").result(
        arm.motion_time(arm.pose(), target) + 10
    )
    with qtbot.waitSignal(session.points_changed, timeout=ms(3 * frame_s(cell_config) + 10)):
        qtbot.mouseClick(d.capture_button, Qt.MouseButton.LeftButton)
    pair = session.points[0]
    expected = services.parts.camera.mapping().table_to_pixel([[220.0, 10.0]])[0]
    assert math.dist(pair.pixel, expected) < 1.0
    assert "needs at least 4" in d.summary.text()
    # A lens model for another resolution is refused; one for this camera is used.
    geometry = services.parts.camera.geometry
    wrong = save_lens(
        tmp_path / "wrong.json", LensModel(geometry.camera_matrix, [0] * 5, (640, 480))
    )
    assert not session.load_lens(wrong)
    assert "wrong.json" in d.last_error and "640x480" in d.last_error
    size = (services.parts.camera.width, services.parts.camera.height)
    right = save_lens(tmp_path / "lens.json", LensModel(geometry.camera_matrix, [0] * 5, size))
    assert session.load_lens(right) and session.lens is not None
    # Test mode without a fit is refused; with arm control off, moves are refused.
    session.test_pixel(600, 500)
    assert "needs a calibration" in d.last_error
    services.arm.set_control_enabled(False)
    with qtbot.waitSignal(session.error, timeout=5000):
        session.visit_grid(3, 3)
    assert "arm control is not enabled" in d.last_error


def test_the_main_window_opens_the_dialog_for_its_cell(qtbot, window, services):
    window.open_calibration()
    dialogs = window.findChildren(CalibrationDialog)
    assert len(dialogs) == 1
    d = dialogs[0]
    assert d.isVisible() and d.session.camera is services.camera
    assert d.session.camera_identity.width == services.parts.camera.width
    qtbot.waitUntil(lambda: d.view.frames_shown > 0, timeout=15_000)
    d.close()
    assert not d.session.running


def test_a_session_without_a_known_resolution_takes_it_from_the_frames(
    qtbot, services, cell_config
):
    services.start()
    session = CalibrationSession(
        services.camera, services.arm, camera_identity=CameraIdentity(name="basler", serial="1")
    )
    d = CalibrationDialog(session)  # a session made elsewhere: the dialog only stops it
    d.show()
    qtbot.waitUntil(
        lambda: services.camera.latest.latest() is not None,
        timeout=ms(30 * frame_s(cell_config) + 10),
    )
    session.refit()  # no points: says so, and learns the image size on the way
    assert "needs at least 4" in d.summary.text()
    assert (session.camera_identity.width, session.camera_identity.height) == (1280, 1024)
    assert session.grid_targets(2, 2)[0].z == session.touch_z_mm
    d.close()
    d.deleteLater()
    session.close()


def test_stop_during_the_grid_stops_the_arm_and_the_grid(qtbot, dialog, services, cell_config):
    d, session = dialog, dialog.session
    arm = services.parts.arm
    with qtbot.waitSignal(
        session.points_changed, timeout=ms(grid_budget_s(session, arm, cell_config))
    ):
        qtbot.mouseClick(d.grid_button, Qt.MouseButton.LeftButton)
    with qtbot.waitSignal(session.error, timeout=ms(grid_budget_s(session, arm, cell_config))):
        qtbot.mouseClick(d.estop_button, Qt.MouseButton.LeftButton)
    qtbot.waitUntil(lambda: not session.busy, timeout=5000)
    assert services.arm.estopped
    assert 1 <= len(session.points) < 9
    assert "emergency stop" in d.last_error or "dropped" in d.last_error
    assert d.grid_button.isEnabled() and not d.cancel_button.isEnabled()
    with qtbot.waitSignal(session.error, timeout=2000):
        session.visit_grid(3, 3)  # refused until the e-stop is reset
    assert "emergency stop is active" in d.last_error
