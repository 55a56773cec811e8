"""Settings: backends, detector, planner, job and the parts' bins, validated, then saved to the
config file.

Values go through the same pydantic models as the config file (so a refusal names the key and
what was expected), then through checks that need more than one key or the file system. A
relative path typed here is resolved against the config file's folder, as the loader does, and
saved as typed; the file keeps its comments and the values not changed here
(:func:`sorter_gui.user_config.save_config`).

The Bins page has a row per bin of the cell's parts: a part's own bin (``[parts.<name>] bin``,
or ``[bins.<name>]`` without ``[parts]``), a shared ``[bins]`` table once for all its parts, and
the reject bin (``job.reject_bin``).
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from PySide6.QtWidgets import (
    QComboBox,
    QDialog,
    QDialogButtonBox,
    QFileDialog,
    QFormLayout,
    QHBoxLayout,
    QLabel,
    QLineEdit,
    QPushButton,
    QTabWidget,
    QVBoxLayout,
    QWidget,
)

from sorter_gui import plugins
from sorter_gui.cell.cell_catalogue import cell_catalogue
from sorter_gui.config import AppConfig, BinConfig, ConfigError, parse_model, resolve_paths
from sorter_gui.domain.arm import ArmLimits
from sorter_gui.domain.catalogue import PAPER_PARTS, CatalogueError, check_catalogue
from sorter_gui.hardware.backend import arm_backend, camera_backend
from sorter_gui.teach.models import model_parts
from sorter_gui.user_config import save_config

log = logging.getLogger(__name__)


def _installed(group: plugins.Group, default: str) -> tuple[str, ...]:
    """The installed backends, the default first."""
    return (default, *(n for n in plugins.installed(group) if n != default))


CHOICES: dict[tuple[str, str], tuple[str, ...]] = {
    ("camera", "backend"): _installed(plugins.CAMERA, "sim"),
    ("arm", "backend"): _installed(plugins.ARM, "sim"),
    ("detector", "kind"): _installed(plugins.DETECTOR, "diffddet"),
    ("planner", "method"): ("best", "ga-nn", "ga", "nn", "exact"),
}
PAGES: dict[str, tuple[tuple[str, str, str], ...]] = {
    "Camera": (
        ("camera", "backend", "Backend"),
        ("camera", "serial", "Basler serial"),
        ("camera", "folder", "Image folder / video"),
        ("camera", "fps", "Frame rate (fps)"),
    ),
    "Arm": (
        ("arm", "backend", "Backend"),
        ("arm", "port", "Serial port"),
        ("arm", "speed_mm_s", "Speed (mm/s)"),
        ("arm", "table_z_mm", "Grip height (mm)"),
        ("arm", "approach_z_mm", "Approach height (mm)"),
    ),
    "Detector": (
        ("detector", "kind", "Detector"),
        ("detector", "model", "DiffDDet model file (empty: the shipped model)"),
        ("detector", "score_threshold", "Score threshold (empty: the model's own)"),
        ("detector", "steps", "Sampling steps"),
        ("detector", "min_map50", "Minimum recorded mAP50 (empty: any)"),
    ),
    "Planner": (
        ("planner", "method", "Method"),
        ("planner", "generations", "Generations"),
        ("planner", "population", "Population"),
        ("planner", "crossover_probability", "Crossover probability"),
        ("planner", "mutation_probability", "Mutation probability"),
        ("planner", "patience", "Patience (generations)"),
    ),
    "Job": (
        ("job", "max_retries", "Retry rounds"),
        ("job", "records", "Job records file (empty: the user's data folder)"),
    ),
}


DEFAULT_LIMITS = ArmLimits()


def semantic_problems(
    config: AppConfig,
    original: AppConfig | None = None,
    limits: ArmLimits = DEFAULT_LIMITS,
    parts: Sequence[str] | None = None,
) -> list[str]:
    """What the models alone cannot check: files, backend pairs, a bin for every part of the
    cell (``parts``, the detector's; default the config's ``[parts]``, else the paper's) and a
    newly chosen model's parts. A model file left as it was in ``original`` may be missing (the
    cell then falls back to the classical detector, and says so); a newly chosen one must
    exist. ``limits`` is kept for callers; the config checks bins against its own
    ``[arm.limits]``."""
    problems = []
    if config.camera.backend == "folder" and (
        config.camera.folder is None or not Path(config.camera.folder).exists()
    ):
        problems.append(
            f"camera.folder: expected an existing folder or video, got {config.camera.folder}"
        )
    unchanged = original is not None and (
        original.detector.kind,
        original.detector.model,
    ) == (config.detector.kind, config.detector.model)
    names = tuple(config.part_names or parts or PAPER_PARTS)
    if config.detector.kind == "diffddet" and not unchanged and config.detector.model is not None:
        model = Path(config.detector.model)
        if not model.is_file():
            problems.append(
                f"detector.model: expected an existing DiffDDet model file, got {model}"
            )
        else:
            found = _model_parts(model)
            if isinstance(found, str):
                problems.append(f"detector.model: {found}")
            elif config.part_names is not None:
                try:
                    check_catalogue(found, config.part_names, model=f"the model {model}")
                except CatalogueError as exc:
                    problems.append(f"detector.model: {exc}")
            else:
                names = found
    arm = arm_backend(config.arm.backend)
    if arm.table is not None and camera_backend(config.camera.backend).table is None:
        problems.append(
            f"arm.backend: the simulated arm needs the simulated camera (camera.backend "
            f"{config.camera.backend} does not show the table arm.backend "
            f"{config.arm.backend} picks from)"
        )
    try:
        cell_catalogue(config, names, arm.default_bins)
    except ConfigError as exc:
        problems.append(str(exc))
    return problems


def _model_parts(model: Path) -> tuple[str, ...] | str:
    """The parts a checkpoint records, or why it cannot be read."""
    try:
        return model_parts(model)
    except ValueError as exc:  # CheckpointError
        return str(exc)


class SettingsDialog(QDialog):
    def __init__(
        self,
        config: AppConfig,
        path: Path | None,
        parent: QWidget | None = None,
        template: Path | None = None,
        parts: Sequence[str] | None = None,
    ) -> None:
        """``path``: the file saved to; ``template``: the file ``config`` was read from, the
        starting point when ``path`` does not exist yet; ``parts``: the cell's parts (default:
        the config's ``[parts]``, else the paper's)."""
        super().__init__(parent)
        self.setWindowTitle("Settings")
        self.config = config
        self.parts = tuple(config.part_names or parts or PAPER_PARTS)
        self.path = path
        self.template = template
        self.saved_config: AppConfig | None = None
        self.fields: dict[tuple[str, str], QLineEdit | QComboBox] = {}
        data = config.model_dump(mode="json")
        tabs = QTabWidget()
        for title, rows in PAGES.items():
            page = QWidget()
            form = QFormLayout(page)
            for section, key, label in rows:
                form.addRow(label, self._field(section, key, data[section].get(key)))
            tabs.addTab(page, title)
        tabs.addTab(self._bins_page(), "Bins")
        self.tabs = tabs
        self.error_label = QLabel()
        self.error_label.setStyleSheet("color: #c00000;")
        self.error_label.setWordWrap(True)
        buttons = QDialogButtonBox(
            QDialogButtonBox.StandardButton.Save | QDialogButtonBox.StandardButton.Cancel
        )
        buttons.accepted.connect(self.save)
        buttons.rejected.connect(self.reject)
        self.buttons = buttons
        where = QLabel(f"Saved to {path}" if path else "No config file: changes apply until exit")
        layout = QVBoxLayout(self)
        layout.addWidget(tabs)
        layout.addWidget(where)
        layout.addWidget(self.error_label)
        layout.addWidget(buttons)

    def _field(self, section: str, key: str, value: Any) -> QWidget:
        choices = CHOICES.get((section, key))
        if choices:
            box = QComboBox()
            box.addItems(choices)
            box.setCurrentText(str(value))
            self.fields[(section, key)] = box
            return box
        edit = QLineEdit("" if value is None else str(value))
        self.fields[(section, key)] = edit
        if key in ("model", "folder"):
            row = QWidget()
            lay = QHBoxLayout(row)
            lay.setContentsMargins(0, 0, 0, 0)
            lay.addWidget(edit, 1)
            browse = QPushButton("Browse…")
            browse.clicked.connect(lambda: self._browse(edit, key))
            lay.addWidget(browse)
            return row
        return edit

    def _bins_page(self) -> QWidget:
        page = QWidget()
        form = QFormLayout(page)
        if not self.config.parts:
            form.addRow(QLabel("Empty: the simulated cell's bins (sim arm only)."))
        for section, label, b in self._bin_rows():
            row = QWidget()
            lay = QHBoxLayout(row)
            lay.setContentsMargins(0, 0, 0, 0)
            for axis in ("x_mm", "y_mm", "z_mm"):
                value = None if b is None else getattr(b, axis)
                edit = QLineEdit("" if value is None else str(value))
                edit.setPlaceholderText(axis)
                self.fields[(section, axis)] = edit
                lay.addWidget(edit)
            form.addRow(label, row)
        return page

    def _bin_rows(self) -> list[tuple[str, str, BinConfig | None]]:
        """(field section, label, bin as configured) of each bin the page edits."""
        config = self.config
        rows: list[tuple[str, str, BinConfig | None]] = []
        shared: dict[str, list[str]] = {}
        for name in self.parts:
            spec = config.parts.get(name)
            if spec is not None and isinstance(spec.bin, BinConfig):
                rows.append((f"parts.{name}", name, spec.bin))
            elif spec is not None and isinstance(spec.bin, str):
                shared.setdefault(spec.bin, []).append(name)
            else:
                rows.append((f"bins.{name}", name, config.bins.get(name)))
        for bin_name, names in shared.items():
            label = f"{bin_name} ({', '.join(names)})"
            rows.append((f"bins.{bin_name}", label, config.bins.get(bin_name)))
        ref = config.job.reject_bin
        if isinstance(ref, str):
            rows.append((f"bins.{ref}", f"reject bin ({ref})", config.bins.get(ref)))
        else:
            rows.append(("job.reject_bin", "reject bin (empty: none)", ref))
        return rows

    def _browse(self, edit: QLineEdit, key: str) -> None:
        if key == "model":
            path, _ = QFileDialog.getOpenFileName(self, "DiffDDet model", edit.text(), "*.pt")
        else:
            path = QFileDialog.getExistingDirectory(self, "Image folder", edit.text())
        if path:
            edit.setText(path)

    def set_value(self, section: str, key: str, value: str) -> None:
        widget = self.fields[(section, key)]
        if isinstance(widget, QComboBox):
            widget.setCurrentText(value)
        else:
            widget.setText(value)

    def collected(self) -> dict[str, Any]:
        data = self.config.model_dump(mode="json")
        bins: dict[str, dict[str, str]] = {}
        in_place: dict[str, dict[str, str]] = {}
        for (section, key), widget in self.fields.items():
            text = widget.currentText() if isinstance(widget, QComboBox) else widget.text().strip()
            if section.startswith("bins."):
                if text:
                    bins.setdefault(section.split(".", 1)[1], {})[key] = text
                continue
            if section.startswith("parts.") or section == "job.reject_bin":
                in_place.setdefault(section, {})
                if text:
                    in_place[section][key] = text
                continue
            data[section][key] = text if text else None
        data["bins"] = bins
        for section, values in in_place.items():
            if section == "job.reject_bin":
                data["job"]["reject_bin"] = values or None
            else:
                data["parts"][section.split(".", 1)[1]]["bin"] = values or None
        return data

    def validate(self) -> AppConfig:
        """The edited config (paths resolved), or ``ConfigError`` with every problem, one per
        line."""
        return self._validated()[0]

    def _validated(self) -> tuple[AppConfig, AppConfig]:
        """(the config with paths resolved, the config as typed)."""
        typed = parse_model(self.collected(), AppConfig, "settings")
        base = self.path.resolve().parent if self.path is not None else Path.cwd()
        config = resolve_paths(typed, base)
        problems = semantic_problems(config, self.config)
        if problems:
            raise ConfigError("\n".join(f"settings: {p}" for p in problems))
        return config, typed

    def save(self) -> None:
        try:
            config, typed = self._validated()
            if self.path is not None:
                save_config(self.path, config, self.config, typed, self.template)
        except (ConfigError, OSError) as exc:
            self.error_label.setText(str(exc))
            log.warning("settings refused: %s", str(exc).replace("\n", "; "))
            return
        self.saved_config = config
        log.info("settings saved to %s", self.path)
        self.accept()
