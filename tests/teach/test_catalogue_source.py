"""The Teach workspace's catalogue is the cell's ``[parts]`` plus the parts taught but not
deployed yet: edits of the cell's parts reach its config file (comments kept) and the running
cell; new parts stay in the project until a model that knows them is deployed."""

from __future__ import annotations

from pathlib import Path

import pytest

from sorter_gui.config import AppConfig, load_app_config, save_toml
from sorter_gui.domain.catalogue import PAPER_PARTS, Catalogue, CatalogueError
from sorter_gui.sim.cell_config import sim_config
from sorter_gui.sim.world import DEFAULT_BINS
from sorter_gui.teach.catalogue import TeachCatalogue, TeachPart
from sorter_gui.teach.catalogue_source import (
    CellConfigCatalogue,
    CellSide,
    ProjectCatalogue,
    catalogue_source,
)


class Cell:
    """A running cell as the workspace sees it: its config file and what it applied."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.config = load_app_config(path)
        self.applied: list[AppConfig] = []

    def side(self) -> CellSide:
        colours = {n: p.rgb for n, p in self.config.parts.items() if p.rgb is not None}
        cat, bins = Catalogue.of(PAPER_PARTS, colours), self.bins()
        parts = TeachCatalogue(tuple(TeachPart(n, cat.rgb(n), bins[n]) for n in PAPER_PARTS))
        return CellSide(parts, self.config, self.path)

    def bins(self) -> dict[str, tuple[float, float, float]]:
        found = {n: self.config.bin_of(n) for n in PAPER_PARTS}
        return {n: (f[1].point if f else DEFAULT_BINS[n]) for n, f in found.items()}

    def apply(self, config: AppConfig) -> None:
        self.config = config
        self.applied.append(config)


@pytest.fixture
def cell(tmp_path: Path) -> Cell:
    path = tmp_path / "cell.toml"
    save_toml(path, sim_config(tmp_path / "jobs.sqlite"))
    path.write_text("# my cell\n" + path.read_text())
    return Cell(path)


def test_the_cells_parts_then_the_taught_ones(tmp_path: Path, cell: Cell) -> None:
    project = tmp_path / "catalogue.toml"
    source = catalogue_source(project, cell.side, cell.apply)
    assert isinstance(source, CellConfigCatalogue)
    assert source.load().names == PAPER_PARTS  # a new project: the cell's parts
    TeachCatalogue.of(["led", "drcode"], {"led": (60.0, 160.0, -20.0)}).save(project)
    loaded = source.load()
    assert loaded.names == (*PAPER_PARTS, "led")
    assert loaded.part("drcode").bin_mm == DEFAULT_BINS["drcode"]  # the cell's, not the file's


def test_a_new_part_stays_in_the_project_until_deployed(tmp_path: Path, cell: Cell) -> None:
    source = CellConfigCatalogue(tmp_path / "catalogue.toml", cell.side, cell.apply)
    with_led = source.load().added("led", bin_mm=(60.0, 160.0, -20.0))
    source.save(with_led)
    assert TeachCatalogue.load(tmp_path / "catalogue.toml").names[-1] == "led"
    assert cell.applied == [] and load_app_config(cell.path).parts == {}


def test_an_edited_bin_or_colour_reaches_the_cells_parts(tmp_path: Path, cell: Cell) -> None:
    source = CellConfigCatalogue(tmp_path / "catalogue.toml", cell.side, cell.apply)
    edited = source.load().with_bin("drcode", (115.0, 160.0, -20.0))
    edited = edited.with_colour("inductance", (1, 2, 3)).added("led")
    source.save(edited)
    saved = load_app_config(cell.path)
    assert tuple(saved.parts) == PAPER_PARTS  # the cell's parts only: led is not deployed
    assert saved.parts["drcode"].bin.point == (115.0, 160.0, -20.0)
    assert saved.parts["stabilivolt"].bin.point == DEFAULT_BINS["stabilivolt"]
    assert saved.parts["inductance"].rgb == (1, 2, 3)
    assert cell.path.read_text().startswith("# my cell")
    assert cell.applied and cell.applied[-1].parts == saved.parts
    assert source.load().part("inductance").rgb == (1, 2, 3)


def test_a_bin_the_cell_cannot_take_is_refused_before_any_write(tmp_path: Path, cell: Cell) -> None:
    source = CellConfigCatalogue(tmp_path / "catalogue.toml", cell.side, cell.apply)
    before = cell.path.read_text()
    too_low = source.load().with_bin("drcode", (200.0, 160.0, -70.0))
    with pytest.raises(CatalogueError, match=r"parts\.drcode\.bin\.z_mm"):
        source.save(too_low)
    assert cell.path.read_text() == before and not (tmp_path / "catalogue.toml").exists()
    assert cell.applied == []


def test_a_mapping_is_the_project_file_alone(tmp_path: Path) -> None:
    source = catalogue_source(tmp_path / "c.toml", {"led": (60.0, 160.0, -20.0)})
    assert isinstance(source, ProjectCatalogue) and source.load().names == ("led",)
