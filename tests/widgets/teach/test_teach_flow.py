"""Teaching the simulated cell from the window, end to end: capture three frames, label them by
mouse and keys, fine-tune a few iterations in a separate process (one photo to train on, one to
choose the model, one kept apart to test it), evaluate on the test photo, deploy, and sort with
the new model."""

from __future__ import annotations

import json

import pytest
from PySide6.QtCore import Qt
from teach_helpers import (
    capture_tables,
    drag,
    frame_timeout,
    ms,
    open_teach,
    redraw_by_hand,
)

from sorter_gui.config import load_app_config
from sorter_gui.sim.cell_config import job_budget_s, sim_config
from sorter_gui.teach.models import read_run_record, scoring_split

#: sorter-train's start (importing torch on a busy machine), a few iterations, one validation
TRAIN_BUDGET_S = 300


@pytest.fixture
def cell_config(tmp_path):
    """The flow sorts at the fixed 0.5 set in the config: one validation photo of 4 parts is
    too few to choose an operating point on (training records none)."""
    # the kind table: the pre-labels are the parts (a stranger pre-labelled would be taught as one)
    config = sim_config(tmp_path / "jobs.sqlite", parts=4, time_scale=0.1, table="apart")
    detector = config.detector.model_copy(update={"score_threshold": 0.5})
    return config.model_copy(update={"detector": detector})


def test_capture_label_train_evaluate_deploy_and_sort(
    qtbot, window, services, cell_config, tmp_path
):
    ws = open_teach(qtbot, window, cell_config)
    capture_tables(qtbot, ws, cell_config, 3)
    frames = ws.folder.frames()
    assert len(frames) == 3
    meta = ws.folder.meta(frames[0])
    assert meta["camera"]["config"]["fps"] == cell_config.camera.fps
    assert meta["camera"]["reported"]["width"] == frames[0].width
    assert len(meta["calibration"]["mapping_sha256"]) == 64
    assert meta["calibration"]["camera"]["width"] == frames[0].width

    # --- label them -----------------------------------------------------------------------
    page = ws.page("Label")
    view = page.editor.view
    parts = ws.catalogue.names
    assert page.list.count() == 3 and page.index == 0
    first = page.editor.labels
    assert first.pending == cell_config.sim.parts  # pre-labelled by the current detector
    view.setFocus()
    target = first.boxes[0]
    redraw_by_hand(qtbot, view, target, parts)
    redrawn = page.editor.labels.boxes[-1]
    assert redrawn.source == "manual" and redrawn.part == target.part
    assert redrawn.rbox.angle == pytest.approx(target.rbox.angle, abs=1.0)
    assert redrawn.direction == target.direction
    qtbot.keyClick(view, Qt.Key.Key_C)  # every part labelled (accepts the rest)
    saved = json.loads(ws.store.path_for(frames[0].image).read_text())
    assert saved["complete"] and all(b["accepted"] for b in saved["boxes"])
    assert len(saved["boxes"]) == cell_config.sim.parts

    qtbot.keyClick(view, Qt.Key.Key_PageDown)
    assert page.index == 1
    second = page.editor.labels
    qtbot.keyClick(view, Qt.Key.Key_Tab)
    qtbot.keyClick(view, Qt.Key.Key_Return)  # accept the first pre-label
    assert not page.editor.labels.boxes[0].pending
    box = page.editor.labels.boxes[1]  # fix the second: move it a little
    drag(qtbot, view, (box.rbox.cx, box.rbox.cy), (box.rbox.cx + 2, box.rbox.cy))
    assert page.editor.labels.boxes[1].rbox.cx != second.boxes[1].rbox.cx
    qtbot.mouseClick(page.accept_button, Qt.MouseButton.LeftButton)
    qtbot.mouseClick(page.complete, Qt.MouseButton.LeftButton)
    assert page.editor.labels.complete and page.editor.labels.pending == 0
    assert page.list.item(0).text().startswith("✓") and page.list.item(2).text().startswith("·")
    qtbot.keyClick(view, Qt.Key.Key_PageDown)  # the third: its pre-labels accepted as they are
    assert page.index == 2
    qtbot.keyClick(view, Qt.Key.Key_C)
    assert json.loads(ws.store.path_for(frames[2].image).read_text())["complete"]

    # --- train ------------------------------------------------------------------------------
    train = ws.page("Train")
    train.iterations.setValue(3)
    train.batch.setValue(1)
    train.val_every.setValue(3)
    train.log_every.setValue(1)
    train.lr.setValue(1e-5)
    shown = []
    services.camera.preview_ready.connect(lambda p: shown.append(p.frame_id))
    with qtbot.waitSignal(ws.training.finished, timeout=ms(TRAIN_BUDGET_S)) as done:
        qtbot.mouseClick(train.start_button, Qt.MouseButton.LeftButton)
        assert not train.start_button.isEnabled() and train.cancel_button.isEnabled()
    outcome = done.args[0]
    assert outcome.ok, (outcome.message, ws.training.tail[-10:])
    run = ws.training.plan.run_dir
    assert outcome.best == run / "best.pt"
    assert "--init" in ws.training.plan.arguments
    record = read_run_record(run)
    assert (record["train_images"], record["val_images"], record["test_images"]) == (1, 1, 1)
    assert train.loss_xy[0] == [1.0, 2.0, 3.0] and train.val_xy[0] == [3.0]
    assert train.progress.value() == 3
    assert len(shown) > 5  # the camera kept running while it trained
    assert train.start_button.isEnabled()

    # --- evaluate ---------------------------------------------------------------------------
    evaluate = ws.page("Evaluate")
    assert evaluate.selected_run() == run
    with qtbot.waitSignal(ws.evaluation.finished, timeout=120_000) as done:
        qtbot.mouseClick(evaluate.evaluate_button, Qt.MouseButton.LeftButton)
    result = done.args[0]
    # scored on the run's test photo, which training never saw
    assert scoring_split(run) == run / "data" / "test"
    assert result.images == 1 and result.ground_truth == cell_config.sim.parts
    assert set(result.new.parts) == set(parts)
    assert evaluate.table.rowCount() == len(parts)
    assert result.current.map50 is not None and result.new.map50 is not None

    # --- deploy, and sort with the new model ------------------------------------------------
    deploy = ws.page("Deploy")
    assert deploy.selected_model() == run / "best.pt"
    assert deploy.deploy_button.isEnabled(), deploy.info.text()
    qtbot.mouseClick(deploy.deploy_button, Qt.MouseButton.LeftButton)
    config = services.parts.config
    assert config.detector.kind == "diffddet"
    assert config.detector.model.parent == ws.project.models
    assert services.detector.detector.name == "diffddet"
    assert load_app_config(tmp_path / "cell.toml").detector.model == config.detector.model

    before = window.view.frames_shown
    window.modes.set_mode("Run")  # the Run view, paused while out of sight, shows frames again
    n = len(services.parts.world.parts)
    arm = services.parts.arm
    qtbot.waitUntil(lambda: window.view.frames_shown > before, timeout=frame_timeout(cell_config))
    with qtbot.waitSignal(services.job.finished, timeout=ms(job_budget_s(arm, config, n))) as job:
        qtbot.mouseClick(window.job_panel.start_button, Qt.MouseButton.LeftButton)
    summary = job.args[0]
    assert summary["state"] == "done" and summary["parts_left"] == 0, summary
    assert services.parts.world.parts == (), (summary, services.detector.detector.score_threshold)
