"""What the cell refuses about its parts, with one message: a model whose parts are not the
config's (both lists named; exit 2 in ``sorter-job``, a dialog in the window), a catalogue the
simulated cell cannot draw, parts the classical detector has no rule for, a part without a bin;
and what it takes without ``[parts]`` (the model's parts, the paper's bins)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from sorter_gui.cell.backends import build_cell, make_detector
from sorter_gui.cell.services import make_services
from sorter_gui.config import ConfigError, load_app_config
from sorter_gui.domain.catalogue import PAPER_PARTS
from sorter_gui.sim.world import DEFAULT_BINS
from sorter_gui.vision.classic import ClassicDetector
from sorter_gui.vision.diffddet.checkpoint import save_checkpoint
from sorter_gui.vision.diffddet.config import ModelConfig
from sorter_gui.vision.diffddet.model import DiffDDet

HEAD = """
[camera]
backend = "sim"
[arm]
backend = "sim"
time_scale = 0.05
[sim]
parts = 4
[job]
records = "jobs.sqlite"
"""


def checkpoint(path: Path, parts: tuple[str, ...]) -> Path:
    torch.manual_seed(0)
    cfg = ModelConfig(input_width=64, input_height=64, parts=parts)
    return save_checkpoint(path, DiffDDet(cfg), {})


def parts_tables(names: tuple[str, ...]) -> str:
    return "".join(
        f"[parts.{n}]\nbin = {{x_mm = {60.0 + 55 * i}, y_mm = 160.0}}\n"
        for i, n in enumerate(names)
    )


def write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "cell.toml"
    path.write_text(HEAD + text)
    return path


def test_a_model_of_other_parts_is_refused_naming_both_lists(tmp_path: Path) -> None:
    model = checkpoint(tmp_path / "m.pt", ("resistor", "led", "fuse"))
    path = write(
        tmp_path,
        f'[detector]\nmodel = "{model}"\n' + parts_tables(("resistor", "led", "dip_ic")),
    )
    with pytest.raises(ConfigError) as info:
        build_cell(load_app_config(path))
    message = str(info.value)
    assert message.startswith("detector.model: the model ")
    assert "knows the parts [resistor, led, fuse]" in message
    assert "[parts] lists [resistor, led, dip_ic]" in message
    assert "lacks dip_ic" in message and "lacks fuse" in message
    # the same parts in another order are the same catalogue
    same = write(
        tmp_path, f'[detector]\nmodel = "{model}"\n' + parts_tables(("fuse", "resistor", "led"))
    )
    cell = build_cell(load_app_config(same))
    assert cell.catalogue.names == ("resistor", "led", "fuse")  # the model's class order


def test_sorter_job_exits_2_and_the_window_shows_a_dialog(tmp_path: Path) -> None:
    model = checkpoint(tmp_path / "m.pt", ("resistor",))
    path = write(tmp_path, f'[detector]\nmodel = "{model}"\n' + parts_tables(("led",)))
    job = subprocess.run(
        [sys.executable, "-m", "sorter_gui.cell.job_cli", "--config", str(path)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert job.returncode == 2 and "Traceback" not in job.stderr
    assert "knows the parts [resistor] but [parts] lists [led]" in job.stderr
    gui = subprocess.run(
        [sys.executable, "-m", "sorter_gui", "--config", str(path), "--quit-after", "0.5"],
        capture_output=True,
        text=True,
        timeout=120,
        env=dict(os.environ, QT_QPA_PLATFORM="offscreen"),
    )
    assert gui.returncode == 2 and "Traceback" not in gui.stderr
    assert "knows the parts [resistor] but [parts] lists [led]" in gui.stderr
    assert "startup error shown in a dialog" in gui.stderr


def test_a_catalogue_the_simulated_cell_cannot_draw_is_refused(tmp_path: Path) -> None:
    path = write(tmp_path, '[detector]\nkind = "classic"\n' + parts_tables(("drcode", "nails")))
    text = path.read_text() + "[parts.nails.classic]\nmin_width_px = 5.0\n"
    path.write_text(text)
    with pytest.raises(ConfigError, match=r"parts: the simulated cell cannot draw nails"):
        build_cell(load_app_config(path))
    # a model's parts without [parts]: named as the model's
    model = checkpoint(tmp_path / "bolts.pt", ("bolt", "nut"))
    path = write(tmp_path, f'[detector]\nmodel = "{model}"\n')
    path.write_text(
        path.read_text() + "[bins.bolt]\nx_mm = 60.0\ny_mm = 160.0\n"
        "[bins.nut]\nx_mm = 115.0\ny_mm = 160.0\n"
    )
    with pytest.raises(ConfigError) as info:
        build_cell(load_app_config(path))
    assert "bolts.pt (its parts): the simulated cell cannot draw bolt, nut" in str(info.value)
    assert "it draws the parts [stabilivolt, drcode, inductance, resistor" in str(info.value)


def test_the_classical_detector_needs_a_rule_for_every_part(tmp_path: Path) -> None:
    path = write(tmp_path, '[detector]\nkind = "classic"\n' + parts_tables(("drcode", "led")))
    with pytest.raises(ConfigError) as info:
        make_detector(load_app_config(path))
    assert str(info.value).startswith("parts.led.classic: the classical detector has no rule")
    # a missing model falls back to it only where it can stand in
    missing = write(
        tmp_path, f'[detector]\nmodel = "{tmp_path / "none.pt"}"\n' + parts_tables(("led",))
    )
    with pytest.raises(ConfigError, match=r"none\.pt cannot be used .* no rule for led"):
        make_detector(load_app_config(missing))
    ruled = missing.read_text() + "[parts.led.classic]\nhue = [170, 10]\n"
    missing.write_text(ruled)
    detector = make_detector(load_app_config(missing))
    assert isinstance(detector, ClassicDetector) and detector.part_names == ("led",)


def test_without_parts_the_cell_sorts_its_models_parts(tmp_path: Path) -> None:
    # the simulated cell's default: the paper's three with today's bins
    cell = build_cell(load_app_config(write(tmp_path, '[detector]\nkind = "classic"\n')))
    assert cell.catalogue.names == PAPER_PARTS and cell.bins == DEFAULT_BINS
    assert set(cell.world.bins) == set(PAPER_PARTS)
    # a model of other parts: their bins from [bins.<part>]; a part without one is named
    model = checkpoint(tmp_path / "m.pt", ("led", "resistor"))
    path = write(
        tmp_path, f'[detector]\nmodel = "{model}"\n[bins.led]\nx_mm = 60.0\ny_mm = 160.0\n'
    )
    with pytest.raises(ConfigError, match=r"bins: no bin for resistor"):
        build_cell(load_app_config(path))
    path.write_text(path.read_text() + "[bins.resistor]\nx_mm = 115.0\ny_mm = 160.0\n")
    cell = build_cell(load_app_config(path))
    assert cell.catalogue.names == ("led", "resistor")
    assert cell.bins == {"led": (60.0, 160.0, -20.0), "resistor": (115.0, 160.0, -20.0)}
    placed = {p.category_name for p in cell.world.parts if p.id.startswith("p")}
    strangers = {p.category_name for p in cell.world.parts if p.id.startswith("s")}
    assert placed and placed <= {"led", "resistor"} and not strangers & {"led", "resistor"}


def test_saved_parts_reach_the_running_cell(tmp_path: Path, qapp) -> None:
    """A saved config with other bins and colours: the job, the overlays' catalogue and the
    simulated table's bins follow at once; a config the detector cannot serve changes
    nothing."""
    path = write(tmp_path, '[detector]\nkind = "classic"\n')
    cell = build_cell(load_app_config(path))
    services = make_services(cell, path)
    try:
        path.write_text(
            path.read_text()
            + '[parts.stabilivolt]\ncolour = "#102030"\nbin = "shared"\n'
            + '[parts.drcode]\nbin = "shared"\n'
            + "[parts.inductance]\nbin = {x_mm = 60.0, y_mm = 160.0}\n"
            + "[bins.shared]\nx_mm = 115.0\ny_mm = 160.0\n"
        )
        services.apply_config(load_app_config(path))
        assert services.job.settings.bins["drcode"] == (115.0, 160.0, -20.0)
        assert services.parts.catalogue.rgb("stabilivolt") == (0x10, 0x20, 0x30)
        assert cell.world.bins == {
            "shared": (115.0, 160.0, -20.0),
            "inductance": (60.0, 160.0, -20.0),
        }
        assert cell.world.bin_for_category("drcode") == (115.0, 160.0, -20.0)
        detector = services.parts.detector
        path.write_text(path.read_text().replace("#102030", "#405060"))
        services.apply_config(load_app_config(path))  # a colour: the same detector
        assert services.parts.detector is detector
        assert services.parts.catalogue.rgb("stabilivolt") == (0x40, 0x50, 0x60)
        before = services.job.settings
        unruled = path.read_text() + "[parts.led]\nbin = {x_mm = 170.0, y_mm = 160.0}\n"
        path.write_text(unruled)
        with pytest.raises(ConfigError, match="no rule for led"):
            services.apply_config(load_app_config(path))
        assert services.job.settings is before and "led" not in services.parts.catalogue
    finally:
        services.shutdown()
