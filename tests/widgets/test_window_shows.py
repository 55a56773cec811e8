"""The window shows what the cell does: the GA plot of every job, a live view that fits the
camera image with labels that never overprint each other, a status bar naming the detector and
the frame size. Each test failed before the change it checks (issue 14)."""

from __future__ import annotations

import itertools
import threading

import numpy as np
import pytest
from PySide6.QtCore import QRectF, Qt

from sorter_gui.calibration.mapping import PlanarMapping
from sorter_gui.cell.job import JobState, PlannedRound
from sorter_gui.cell.tasks import tasks_from_detections
from sorter_gui.planning import PlanItem, PlanProblem, plan
from sorter_gui.planning.problem import order_length
from sorter_gui.sim.cell_config import job_budget_s
from sorter_gui.vision.detection import Detection
from sorter_gui.widgets.plan_panel import JOB_RUN, REFERENCE_RUNS, PlanPanel


def ms(seconds: float) -> int:
    return int(seconds * 1000)


def frame_timeout(config) -> int:
    return ms(30 / config.camera.fps + 10)


def _overlap(a: QRectF, b: QRectF) -> float:
    r = a.intersected(b)
    return max(0.0, r.width()) * max(0.0, r.height())


def test_every_job_plots_both_gas_against_the_plan_used_and_the_lower_bound(
    qtbot, window, services, cell_config
):
    plans: list[PlannedRound] = []
    services.job.planned.connect(plans.append)
    qtbot.waitUntil(lambda: window.view.frames_shown > 0, timeout=frame_timeout(cell_config))
    services.job.start()
    # the window started both GAs in the planner thread when the job planned (its slot runs
    # before this test's): they stream while the job goes on
    qtbot.waitUntil(lambda: bool(plans) and not services.planner.busy, timeout=60_000)
    services.job.stop()
    qtbot.waitUntil(
        lambda: not services.job.running,
        timeout=ms(job_budget_s(services.parts.arm, cell_config, 1)),
    )
    plot = window.plan_panel.plot
    paper, seeded = REFERENCE_RUNS["ga"], REFERENCE_RUNS["ga-nn"]
    qtbot.waitUntil(lambda: plot.curve_points(paper) > 1 and plot.curve_points(seeded) > 1)
    # the default planner solves these few parts exactly: no curve of one dot for it
    assert plans[0].result.generations == 0 and JOB_RUN not in plot.runs
    assert plot.runs[paper]["gen"][0] == 0 and plot.runs[paper]["gen"] == sorted(
        plot.runs[paper]["gen"]
    )
    plan_mm, bound_mm = plans[0].length_mm, plans[0].lower_bound_mm
    assert plot.legend_texts() == [
        f"plan used: {plan_mm:.0f} mm",
        f"lower bound: {bound_mm:.0f} mm",
        "paper's GA",
        "GA seeded with nearest neighbour",
    ]
    # no GA run beats the plan used, none goes below the lower bound
    for run in (paper, seeded):
        assert min(plot.runs[run]["best"]) >= plan_mm - 1e-6 >= bound_mm - 1e-6
    # axes: generations from 0, millimetres, no SI-prefix scaling
    for axis in ("bottom", "left"):
        label = plot.getAxis(axis).labelString()
        assert "x0.001" not in label and "(x" not in label and "×" not in label
    assert "generation" in plot.getAxis("bottom").labelString()
    assert "path length (mm)" in plot.getAxis("left").labelString()
    (x0, x1), (y0, y1) = plot.getViewBox().viewRange()
    assert x0 >= 0 and x1 >= max(plot.runs[paper]["gen"][-1], plot.runs[seeded]["gen"][-1])
    assert y0 <= bound_mm and y1 >= max(plot.runs[paper]["best"])


def test_the_plan_event_carries_the_whole_round(qtbot, window, services, cell_config):
    plans: list[PlannedRound] = []
    where: list[bool] = []
    services.job.planned.connect(
        lambda p: (
            plans.append(p),
            where.append(threading.current_thread() is threading.main_thread()),
        )
    )
    qtbot.waitUntil(lambda: window.view.frames_shown > 0, timeout=frame_timeout(cell_config))
    with qtbot.waitSignal(
        services.job.finished,
        timeout=ms(job_budget_s(services.parts.arm, cell_config, cell_config.sim.parts)),
    ) as blocker:
        qtbot.mouseClick(window.job_panel.start_button, Qt.MouseButton.LeftButton)
    summary = blocker.args[0]
    first = plans[0]
    assert where == [True] * len(plans)  # delivered in the GUI thread
    assert [i.id for i in first.problem.items] == [t.id for t in first.tasks]
    assert [t.id for t in first.ordered] == list(first.result.order_ids(first.problem))
    assert first.detection_order_mm == pytest.approx(
        order_length(first.problem, range(len(first.tasks)))
    )
    assert summary["path_mm"] == {
        "planned": round(first.length_mm, 1),
        "detection_order": round(first.detection_order_mm, 1),
    }
    # the window shows the job's own figures of the last round planned, not ones it worked out
    # again (on the hostile table rounds follow for the parts that waited for a neighbour)
    last = plans[-1]
    text = window.plan_panel.summary.text()
    assert f"{last.length_mm:.0f} mm" in text and f"{last.detection_order_mm:.0f} mm" in text
    start = window._pixels([last.problem.start])[0]
    assert window.view.plan_layer.start_pixel == pytest.approx(tuple(start))


def _planned_round(round: int, n: int, seed: int, method: str = "best") -> PlannedRound:
    """A round of ``n`` random parts, planned by the default planner."""
    rng = np.random.default_rng(seed)
    mapping = PlanarMapping([[0.0, -0.1, 250.0], [-0.1, 0.0, 60.0], [0.0, 0.0, 1.0]])
    detections = [
        Detection((u, v, u + 30, v + 20), int(rng.integers(3)), int(rng.integers(4)), 0.9)
        for u, v in rng.uniform(0, 600, (n, 2))
    ]
    bins = {
        "stabilivolt": (60.0, 240.0, -20.0),
        "drcode": (60.0, -240.0, -20.0),
        "inductance": (300.0, 200.0, -20.0),
    }
    tasks = tasks_from_detections(
        detections, mapping, bins, -50.0, id_prefix=f"r{round}p", names=tuple(bins)
    )
    items = tuple(PlanItem(t.id, t.pick[:2], t.drop[:2]) for t in tasks)
    problem = PlanProblem(start=(200.0, 0.0), items=items)
    result = plan(problem, method)
    return PlannedRound(round, problem, tuple(tasks), result, order_length(problem, range(n)))


def test_retry_rounds_have_their_own_plot_and_a_selector(qtbot):
    panel = PlanPanel()
    qtbot.addWidget(panel)
    try:
        first, retry = _planned_round(0, 8, 1), _planned_round(1, 3, 2)
        # the job's own planner streamed generations while it planned: kept only when it bred
        # some (the default planner solves these exactly: one dot, dropped)
        panel.plot.add_generation(0, JOB_RUN, first.result.history[0])
        panel.show_plan(first)
        assert first.result.generations == 0 and JOB_RUN not in panel.plot.runs
        bred = _planned_round(0, 8, 1, method="ga")
        for stats in bred.result.history:
            panel.plot.add_generation(0, JOB_RUN, stats)
        panel.show_plan(bred)
        assert len(panel.plot.runs[JOB_RUN]["gen"]) == bred.result.generations + 1 > 2
        panel.show_plan(first)
        assert not panel.round_box.isVisibleTo(panel)
        panel.show_plan(retry)
        assert panel.round_box.isVisibleTo(panel) and panel.round_box.count() == 2
        assert panel.plot.shown_round == 1
        assert f"plan used: {retry.length_mm:.0f} mm" in panel.plot.legend_texts()
        assert "retry 1" in panel.summary.text()
        assert panel.table.rowCount() == 3
        panel.round_box.setCurrentIndex(0)
        assert panel.plot.shown_round == 0
        assert f"plan used: {first.length_mm:.0f} mm" in panel.plot.legend_texts()
        assert "first plan" in panel.summary.text()
    finally:
        panel.plot.stop()


def test_the_live_view_fits_the_camera_image_not_the_bins(qtbot, window, services, cell_config):
    view = window.view
    qtbot.waitUntil(lambda: view.frames_shown > 0, timeout=frame_timeout(cell_config))
    w, h = services.parts.camera.width, services.parts.camera.height
    layer = view.plan_layer
    assert any(layer.outside(p) for p in layer.bins.values())  # bins off the image exist
    for size in ((900, 700), (600, 800)):
        window.resize(*size)
        qtbot.waitUntil(lambda: not view._user_zoomed)
        view.fit()
        visible = view.mapToScene(view.viewport().rect()).boundingRect()
        assert visible.contains(QRectF(0, 0, w, h).adjusted(2, 2, -2, -2))
        # the image fills the view along one side (a few pixels of fitInView's margin)
        assert min(visible.width() / w, visible.height() / h) < 1.02
    # the off-image bins are drawn at the image's edge, pointing outwards
    for p in layer.bins.values():
        at = layer.edge_point(p, 4.0)
        assert 0 <= at[0] <= w and 0 <= at[1] <= h
    assert layer.boundingRect().width() < 1.2 * w


def _touching_parts() -> list[Detection]:
    """A row of parts side by side and a second row right under it: every label's first choice
    (above its box, as before) is taken by a neighbour's."""
    out = []
    for row, col in itertools.product(range(2), range(6)):
        x0, y0 = 300 + 34 * col, 300 + 28 * row
        out.append(Detection((x0, y0, x0 + 34, y0 + 28), (row + col) % 3, col % 4, 0.9))
    return out


def test_labels_of_touching_parts_do_not_overprint_each_other(qtbot, window, cell_config):
    view = window.view
    qtbot.waitUntil(lambda: view.frames_shown > 0, timeout=frame_timeout(cell_config))
    window.live_detections = False  # only the parts set here
    layer = view.detection_layer
    frame = QRectF(0, 0, *view.frame_size)
    for zoom in (1.0, 0.6, 2.5):
        view.zoom(zoom)
        layer.set_detections(_touching_parts())
        labels = layer.visible_labels()
        assert len(labels) == 12
        rects = [label.sceneBoundingRect() for label in labels]
        for a, b in itertools.combinations(rects, 2):
            assert _overlap(a, b) == 0.0
        assert all(frame.contains(r) for r in rects)
        # each keeps its on-screen size whatever the zoom
        on_screen = view.mapFromScene(rects[0]).boundingRect()
        assert on_screen.height() == pytest.approx(labels[0].boundingRect().height(), abs=2)
    assert "direction" in labels[0].toolTip() and "score 0.90" in labels[0].toolTip()


def test_the_live_view_shows_the_live_detectors_results_as_they_come(
    qtbot, window, services, cell_config
):
    view = window.view
    qtbot.waitUntil(lambda: view.live_detections_shown >= 3, timeout=frame_timeout(cell_config))
    assert len(view.detection_layer.detections) >= cell_config.sim.parts
    window.live_detections = False  # switched off: results arrive but are not shown
    shown = view.live_detections_shown
    detected = services.detector._worker.detected
    qtbot.waitUntil(lambda: services.detector._worker.detected >= detected + 2)
    assert view.live_detections_shown == shown


def test_the_status_bar_names_the_detector_and_the_frame_size(qtbot, window, services, cell_config):
    qtbot.waitUntil(lambda: window.view.frames_shown > 0, timeout=frame_timeout(cell_config))
    window.update_status()
    camera = services.parts.camera
    assert f"{camera.width}x{camera.height}" in window.status_labels["camera"].text()
    assert window.status_labels["detector"].text().startswith("detector classical ")
    assert "classical" in window.status_labels["detector"].toolTip()


def test_a_job_state_listener_reads_the_jobs_own_state_never_an_older_one(
    qtbot, window, services, cell_config
):
    # the job holds its state; the GUI's listeners get each change, in order, a moment later
    seen: list[tuple[JobState, JobState]] = []
    services.job.state_changed.connect(lambda state, _r: seen.append((state, services.job.state)))
    qtbot.waitUntil(lambda: window.view.frames_shown > 0, timeout=frame_timeout(cell_config))
    services.job.start()
    qtbot.waitUntil(lambda: any(s is JobState.PICKING for s, _ in seen), timeout=20_000)
    services.job.stop()
    qtbot.waitUntil(lambda: services.job.summary is not None, timeout=20_000)
    delivered = [state for state, _ in seen]
    assert delivered[0] is JobState.CAPTURING and delivered[-1] is JobState.STOPPED
    for i, (_state, held) in enumerate(seen):
        assert held in delivered[i:], (i, seen)  # the state delivered or a later one
    assert services.job.state is JobState.STOPPED and not services.job.running
    assert window.job_panel.start_button.isEnabled()
