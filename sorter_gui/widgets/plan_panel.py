"""The plan panel: GA convergence (best and mean length per generation, one pair of curves per
run, e.g. plain vs NN-seeded GA as in the paper's Fig. 8) and the pick-order table."""

from __future__ import annotations

from collections.abc import Sequence

import pyqtgraph as pg
from PySide6.QtCore import Qt, QTimer, Signal, Slot
from PySide6.QtGui import QBrush
from PySide6.QtWidgets import (
    QHBoxLayout,
    QLabel,
    QPushButton,
    QSplitter,
    QTableWidget,
    QTableWidgetItem,
    QVBoxLayout,
    QWidget,
)

from sorter_gui.cell.tasks import PickTask, direction_name
from sorter_gui.planning import GenerationStats, PlanResult
from sorter_gui.widgets.style import STATUS_COLORS

RUN_COLORS = ("#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e")
COLUMNS = ("Order", "Part", "Category", "Direction", "Grasp r (°)", "Status")


class ConvergencePlot(pg.PlotWidget):
    def __init__(self, parent: QWidget | None = None) -> None:
        super().__init__(parent, background="w")
        self.setLabel("bottom", "generation")
        self.setLabel("left", "path length (mm)")
        self.showGrid(x=True, y=True, alpha=0.3)
        self.addLegend(offset=(-10, 10))
        self.runs: dict[str, dict[str, list[float]]] = {}
        self._curves: dict[str, tuple[pg.PlotDataItem, pg.PlotDataItem]] = {}
        self._dirty = False
        self._timer = QTimer(self)
        self._timer.timeout.connect(self._redraw)
        self._timer.start(100)  # coalesce hundreds of generations into ~10 redraws a second

    def stop(self) -> None:
        self._timer.stop()

    def clear_runs(self) -> None:
        for best, mean in self._curves.values():
            self.removeItem(best)
            self.removeItem(mean)
        self._curves.clear()
        self.runs.clear()

    def remove_run(self, run: str) -> None:
        curves = self._curves.pop(run, None)
        if curves is not None:
            for curve in curves:
                self.removeItem(curve)
        self.runs.pop(run, None)

    def add_generation(self, run: str, stats: GenerationStats) -> None:
        data = self.runs.setdefault(run, {"gen": [], "best": [], "mean": []})
        data["gen"].append(stats.generation)
        data["best"].append(stats.best)
        data["mean"].append(stats.mean)
        self._dirty = True

    @Slot()
    def _redraw(self) -> None:
        if not self._dirty:
            return
        self._dirty = False
        for run, data in self.runs.items():
            if run not in self._curves:
                color = RUN_COLORS[len(self._curves) % len(RUN_COLORS)]
                best = self.plot(
                    [],
                    [],
                    pen=pg.mkPen(color, width=2),
                    name=f"{run} best",
                    symbol="o",
                    symbolSize=4,
                    symbolBrush=color,
                    symbolPen=None,
                )
                mean = self.plot(
                    [],
                    [],
                    pen=pg.mkPen(color, width=1, style=Qt.PenStyle.DashLine),
                    name=f"{run} mean",
                )
                self._curves[run] = (best, mean)
            best, mean = self._curves[run]
            best.setData(data["gen"], data["best"])
            mean.setData(data["gen"], data["mean"])

    def curve_points(self, run: str) -> int:
        """Points drawn for ``run``'s best curve (0 before the first redraw)."""
        if run not in self._curves:
            return 0
        x, _ = self._curves[run][0].getData()
        return 0 if x is None else len(x)


class PickTable(QTableWidget):
    def __init__(self, parent: QWidget | None = None) -> None:
        super().__init__(0, len(COLUMNS), parent)
        self.setHorizontalHeaderLabels(COLUMNS)
        self.verticalHeader().setVisible(False)
        self.setEditTriggers(QTableWidget.EditTrigger.NoEditTriggers)
        self.setSelectionBehavior(QTableWidget.SelectionBehavior.SelectRows)
        self.horizontalHeader().setStretchLastSection(True)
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
            "planned",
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
        brush = QBrush(STATUS_COLORS.get(status, STATUS_COLORS["planned"]))
        for col in range(len(COLUMNS)):
            self.item(row, col).setBackground(brush)
        if status == "picking":
            self.scrollToItem(item)

    def status_of(self, part: str) -> str | None:
        row = self._rows.get(part)
        return None if row is None else self.item(row, len(COLUMNS) - 1).text()


class PlanPanel(QWidget):
    compare_requested = Signal()

    def __init__(self, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self.plot = ConvergencePlot()
        self.table = PickTable()
        self.summary = QLabel("no plan yet")
        self.compare_button = QPushButton("Compare GA vs NN-seeded GA")
        self.compare_button.setToolTip(
            "Plan the last detected parts with the plain GA and the NN-seeded GA (Fig. 8)"
        )
        self.compare_button.setEnabled(False)
        self.compare_button.clicked.connect(self.compare_requested)
        top = QHBoxLayout()
        top.addWidget(self.summary, 1)
        top.addWidget(self.compare_button)
        splitter = QSplitter(Qt.Orientation.Vertical)
        splitter.addWidget(self.plot)
        splitter.addWidget(self.table)
        layout = QVBoxLayout(self)
        layout.addLayout(top)
        layout.addWidget(splitter, 1)

    def show_result(self, label: str, result: PlanResult, detection_order_mm: float | None) -> None:
        text = (
            f"{label}: {result.length:.0f} mm in {result.generations} generations"
            f" (≤ {100 * result.gap_bound:.1f}% above optimum)"
        )
        if detection_order_mm:
            text += f"; detection order {detection_order_mm:.0f} mm"
        self.summary.setText(text)
