"""The plan panel: how the GA converges on this job's parts (the paper's GA and the GA seeded
with nearest neighbour, as in the paper's Fig. 8, streaming while they run) against the plan the
job actually uses and the lower bound; a selector for retry rounds; the pick-order table."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import pyqtgraph as pg
from PySide6.QtCore import Qt, QTimer, Signal, Slot
from PySide6.QtGui import QBrush
from PySide6.QtWidgets import (
    QComboBox,
    QHBoxLayout,
    QHeaderView,
    QLabel,
    QPushButton,
    QSplitter,
    QTableWidget,
    QTableWidgetItem,
    QVBoxLayout,
    QWidget,
)

from sorter_gui.cell.job_events import PickOutcome, PlannedRound
from sorter_gui.cell.tasks import PickTask, direction_name
from sorter_gui.domain.states import PickStatus
from sorter_gui.planning import GenerationStats
from sorter_gui.widgets.style import PLANNED, STATUS_COLORS

COLUMNS = ("Order", "Part", "Category", "Direction", "Grasp r (°)", "Status")
# the two GAs every job's plot shows, by planner method
REFERENCE_RUNS = {"ga": "paper's GA", "ga-nn": "GA seeded with nearest neighbour"}
JOB_RUN = "plan used, per generation"  # the job's own planner, when it bred generations
METHOD_NAMES = {
    "ga": "the paper's GA",
    "ga-nn": "the GA seeded with nearest neighbour",
    "best": "NN-seeded GA + local search, exact up to 12 parts",
    "nn": "nearest neighbour",
    "exact": "exact (Held-Karp)",
}
RUN_STYLE = {  # colour, width
    REFERENCE_RUNS["ga"]: ("#d62728", 2.0),
    REFERENCE_RUNS["ga-nn"]: ("#2ca02c", 2.0),
    JOB_RUN: ("#1f77b4", 1.5),
}
PLAN_COLOR = "#1f77b4"
BOUND_COLOR = "#222222"


def round_name(round: int) -> str:
    return "first plan" if round == 0 else f"retry {round}"


@dataclass
class RoundPlot:
    """What the plot shows for one planning round."""

    runs: dict[str, dict[str, list[float]]] = field(default_factory=dict)
    plan_mm: float | None = None
    bound_mm: float | None = None


class ConvergencePlot(pg.PlotWidget):
    """Best path length per generation, one curve per run, for one round at a time, with the
    plan used and the lower bound as horizontal reference lines."""

    def __init__(self, parent: QWidget | None = None) -> None:
        super().__init__(parent, background="w")
        self.setLabel("bottom", "generation")
        self.setLabel("left", "path length (mm)")
        for axis in ("bottom", "left"):
            self.getAxis(axis).enableAutoSIPrefix(False)  # never "(x0.001)" or "(x1e3)"
        self.getViewBox().setLimits(xMin=0)
        self.showGrid(x=True, y=True, alpha=0.3)
        self.legend = self.addLegend(
            offset=(-10, 10),
            labelTextColor="k",
            brush=pg.mkBrush(255, 255, 255, 210),
            pen=pg.mkPen("#999999"),
        )
        self.rounds: dict[int, RoundPlot] = {}
        self.shown_round = 0
        self._curves: dict[str, pg.PlotDataItem] = {}
        self._lines: list[pg.PlotDataItem] = []
        self._dirty = False
        self._rebuild = False
        self._timer = QTimer(self)
        self._timer.timeout.connect(self._redraw)
        self._timer.start(100)  # coalesce hundreds of generations into ~10 redraws a second

    def stop(self) -> None:
        self._timer.stop()

    @property
    def runs(self) -> dict[str, dict[str, list[float]]]:
        """The shown round's runs (name → generations, best and mean lengths)."""
        return self._round(self.shown_round).runs

    def _round(self, round: int) -> RoundPlot:
        return self.rounds.setdefault(round, RoundPlot())

    def clear_runs(self) -> None:
        self.rounds.clear()
        self.shown_round = 0
        self._rebuild = self._dirty = True
        self._redraw()

    def set_references(self, round: int, plan_mm: float, bound_mm: float) -> None:
        data = self._round(round)
        data.plan_mm, data.bound_mm = plan_mm, bound_mm
        if round == self.shown_round:
            self._rebuild = self._dirty = True

    def remove_run(self, round: int, run: str) -> None:
        self._round(round).runs.pop(run, None)
        if round == self.shown_round:
            self._rebuild = self._dirty = True

    def add_generation(self, round: int, run: str, stats: GenerationStats) -> None:
        data = self._round(round).runs.setdefault(run, {"gen": [], "best": [], "mean": []})
        data["gen"].append(stats.generation)
        data["best"].append(stats.best)
        data["mean"].append(stats.mean)
        if round == self.shown_round:
            self._dirty = True

    def show_round(self, round: int) -> None:
        if round != self.shown_round:
            self.shown_round = round
            self._rebuild = self._dirty = True
            self._redraw()  # at once: the summary beside the plot already shows this round

    def _clear_items(self) -> None:
        for item in [*self._curves.values(), *self._lines]:
            self.removeItem(item)
        self._curves.clear()
        self._lines.clear()
        self.legend.clear()

    @Slot()
    def _redraw(self) -> None:
        if not self._dirty:
            return
        self._dirty = False
        data = self._round(self.shown_round)
        if self._rebuild:
            self._rebuild = False
            self._clear_items()
            refs = (
                (data.plan_mm, f"plan used: {data.plan_mm or 0:.0f} mm", PLAN_COLOR, 4.0, None),
                (
                    data.bound_mm,
                    f"lower bound: {data.bound_mm or 0:.0f} mm",
                    BOUND_COLOR,
                    1.5,
                    Qt.PenStyle.DashLine,
                ),
            )
            for value, name, color, width, style in refs:
                if value is not None:
                    pen = pg.mkPen(color, width=width, style=style or Qt.PenStyle.SolidLine)
                    line = self.plot([], [], pen=pen, name=name)
                    line.setData([0.0, 1.0], [value, value])
                    self._lines.append(line)
        for run, values in data.runs.items():
            if run not in self._curves:
                color, width = RUN_STYLE.get(run, ("#9467bd", 1.5))
                self._curves[run] = self.plot(
                    [],
                    [],
                    pen=pg.mkPen(color, width=width),
                    name=run,
                    symbol="o" if run == JOB_RUN else None,
                    symbolSize=4,
                    symbolBrush=color,
                    symbolPen=None,
                )
            self._curves[run].setData(values["gen"], values["best"])
        last = max((v["gen"][-1] for v in data.runs.values() if v["gen"]), default=0)
        for line in self._lines:
            _, y = line.getData()
            line.setData([0.0, float(max(last, 1))], y)

    def curve_points(self, run: str) -> int:
        """Points drawn for ``run``'s curve in the shown round (0 before the first redraw)."""
        if run not in self._curves:
            return 0
        x, _ = self._curves[run].getData()
        return 0 if x is None else len(x)

    def legend_texts(self) -> list[str]:
        return [label.text for _sample, label in self.legend.items]


class PickTable(QTableWidget):
    def __init__(self, parent: QWidget | None = None) -> None:
        super().__init__(0, len(COLUMNS), parent)
        self.setHorizontalHeaderLabels(COLUMNS)
        self.verticalHeader().setVisible(False)
        self.setEditTriggers(QTableWidget.EditTrigger.NoEditTriggers)
        self.setSelectionBehavior(QTableWidget.SelectionBehavior.SelectRows)
        header = self.horizontalHeader()
        for col in range(len(COLUMNS) - 1):
            header.setSectionResizeMode(col, QHeaderView.ResizeMode.ResizeToContents)
        header.setStretchLastSection(True)
        self._rows: dict[str, int] = {}

    def set_plan(self, ordered: Sequence[PickTask]) -> None:
        self.setRowCount(0)
        self._rows.clear()
        for order, task in enumerate(ordered, start=1):
            self.add_row(order, task)

    def add_row(self, order: int, task: PickTask) -> None:
        row = self.rowCount()
        self.insertRow(row)
        values = (
            str(order),
            task.id,
            task.category_name,
            direction_name(task.direction),
            f"{task.r:.1f}",
            PLANNED,
        )
        for col, value in enumerate(values):
            self.setItem(row, col, QTableWidgetItem(value))
        self._rows[task.id] = row

    def set_status(self, part: str, status: str, error: str | None = None) -> None:
        row = self._rows.get(part)
        if row is None:
            return
        item = self.item(row, len(COLUMNS) - 1)
        item.setText(status if not error else f"{status}: {error}")
        brush = QBrush(STATUS_COLORS.get(status, STATUS_COLORS[PLANNED]))
        for col in range(len(COLUMNS)):
            self.item(row, col).setBackground(brush)
        if status == PickStatus.PICKING:
            self.scrollToItem(item)

    @Slot(object)
    def on_pick(self, outcome: PickOutcome) -> None:
        self.set_status(outcome.task.id, outcome.status, outcome.error)


class PlanPanel(QWidget):
    compare_requested = Signal()

    def __init__(self, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self.plot = ConvergencePlot()
        self.table = PickTable()
        self.plans: dict[int, PlannedRound] = {}
        self.summary = QLabel("no plan yet")
        self.summary.setWordWrap(True)
        self.round_box = QComboBox()
        self.round_box.setToolTip("Which planning round the plot shows (retry rounds re-plan)")
        self.round_box.setVisible(False)
        self.round_box.currentIndexChanged.connect(self._round_chosen)
        self.compare_button = QPushButton("Run the GAs again")
        self.compare_button.setToolTip(
            "Plan the shown round's parts again with the paper's GA and the GA seeded with"
            " nearest neighbour (Fig. 8); every job runs them by itself"
        )
        self.compare_button.setEnabled(False)
        self.compare_button.clicked.connect(self.compare_requested)
        top = QHBoxLayout()
        top.addWidget(self.summary, 1)
        top.addWidget(self.round_box)
        top.addWidget(self.compare_button)
        splitter = QSplitter(Qt.Orientation.Vertical)
        splitter.addWidget(self.plot)
        splitter.addWidget(self.table)
        splitter.setSizes([330, 270])
        layout = QVBoxLayout(self)
        layout.addLayout(top)
        layout.addWidget(splitter, 1)

    @property
    def shown_plan(self) -> PlannedRound | None:
        return self.plans.get(self.plot.shown_round)

    @Slot(int, object, object)
    def on_job_detected(self, round: int, _frame: object, _tasks: object) -> None:
        if round == 0:  # a new job, or a new run of a resumed one
            self.clear()

    @Slot(int, object)
    def on_job_generation(self, round: int, stats: GenerationStats) -> None:
        self.plot.add_generation(round, JOB_RUN, stats)

    def clear(self) -> None:
        """A new job: no rounds yet."""
        self.plans.clear()
        self.plot.clear_runs()
        self.round_box.blockSignals(True)
        self.round_box.clear()
        self.round_box.blockSignals(False)
        self.round_box.setVisible(False)

    def show_plan(self, plan: PlannedRound) -> None:
        """A round was planned: its references on the plot (shown), its picks in the table."""
        self.plans[plan.round] = plan
        self.plot.set_references(plan.round, plan.length_mm, plan.lower_bound_mm)
        if plan.result.generations == 0:  # planned without breeding: no curve of one dot
            self.plot.remove_run(plan.round, JOB_RUN)
        self.round_box.blockSignals(True)
        if self.round_box.findData(plan.round) < 0:
            self.round_box.addItem(round_name(plan.round), plan.round)
        self.round_box.setCurrentIndex(self.round_box.findData(plan.round))
        self.round_box.blockSignals(False)
        self.round_box.setVisible(self.round_box.count() > 1)
        self.plot.show_round(plan.round)
        self.table.set_plan(plan.ordered)
        self._show_summary(plan)

    def _show_summary(self, plan: PlannedRound) -> None:
        result = plan.result
        gap = 100 * result.gap_bound
        quality = "the shortest possible" if gap < 0.05 else f"≤ {gap:.1f} % above the shortest"
        self.summary.setText(
            f"{round_name(plan.round)}: {len(plan.tasks)} picks, path {plan.length_mm:.0f} mm"
            f" ({quality}); in detection order {plan.detection_order_mm:.0f} mm"
        )
        self.summary.setToolTip(
            f"planned by {METHOD_NAMES.get(result.method, result.method)} in"
            f" {result.generations} generations; lower bound {plan.lower_bound_mm:.0f} mm"
        )

    @Slot(int)
    def _round_chosen(self, index: int) -> None:
        round = self.round_box.itemData(index)
        if round is None:
            return
        self.plot.show_round(round)
        if (plan := self.plans.get(round)) is not None:
            self._show_summary(plan)
