"""``[parts.<name>]`` in the cell config: colour, bin (in place, shared by name, or the
compatibility ``[bins.<name>]``), the classical detector's rule, the reject bin; every refusal
names its key."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from sorter_gui.config import AppConfig, ConfigError, load_app_config
from sorter_gui.domain.part_rules import PAPER_RULES, PartRule

EXAMPLE = """
[parts.resistor]
colour = "#c8a060"
bin = {x_mm = 150.0, y_mm = 160.0}

[parts.led]
colour = [255, 40, 40]
bin = "small"
[parts.led.classic]
hue = [170, 10]
min_width_px = 8.0

[parts.fuse]
bin = "small"

[bins.small]
x_mm = 225.0
y_mm = 165.0
z_mm = -15.0

[bins.reject]
x_mm = 190.0
y_mm = -165.0

[job]
reject_bin = "reject"
"""


def load(tmp_path: Path, text: str) -> AppConfig:
    path = tmp_path / "cell.toml"
    path.write_text(text)
    return load_app_config(path)


def refused(tmp_path: Path, text: str) -> str:
    with pytest.raises(ConfigError) as info:
        load(tmp_path, text)
    return str(info.value)


def test_the_documented_example(tmp_path: Path) -> None:
    config = load(tmp_path, EXAMPLE)
    assert config.part_names == ("resistor", "led", "fuse")
    assert config.parts["resistor"].rgb == (0xC8, 0xA0, 0x60)
    assert config.parts["led"].rgb == (255, 40, 40) and config.parts["fuse"].rgb is None
    assert config.bin_of("resistor") == ("resistor", config.parts["resistor"].bin)
    assert config.bin_of("led")[0] == config.bin_of("fuse")[0] == "small"
    assert config.bin_of("fuse")[1].point == (225.0, 165.0, -15.0)
    assert config.reject() == ("reject", config.bins["reject"])
    assert config.classic_rule("led") == PartRule("led", (170, 10), 0.4, 8.0, None)
    assert config.classic_rule("resistor") is None  # no rule of its own, no default
    # the paper's parts have default rules, so the classical detector needs no table for them
    assert config.classic_rule("drcode") == PAPER_RULES[1]


def test_without_parts_the_bins_table_is_the_compatibility_spelling(tmp_path: Path) -> None:
    config = load(tmp_path, "[bins.drcode]\nx_mm = 150.0\ny_mm = 200.0\n")
    assert config.part_names is None
    assert config.bin_of("drcode")[1].point == (150.0, 200.0, -20.0)
    assert config.bin_of("stabilivolt") is None  # the simulated cell's default, or refused


@pytest.mark.parametrize("count", [1, 3, 7])
def test_one_to_n_parts(tmp_path: Path, count: int) -> None:
    places = [(150.0 + 20 * (i % 4), (160.0 if i < 4 else -160.0)) for i in range(count)]
    text = "".join(
        f"[parts.p{i}]\nbin = {{x_mm = {x}, y_mm = {y}}}\n" for i, (x, y) in enumerate(places)
    )
    assert load(tmp_path, text).part_names == tuple(f"p{i}" for i in range(count))


BIN = "bin = {x_mm = 200.0, y_mm = 150.0}\n"


@pytest.mark.parametrize(
    ("text", "key", "expected"),
    [
        ("[parts.led]\ncolour = '#00ff00'\n", "parts.led.bin", "the part has no bin"),
        ("[parts.led]\nbin = 'small'\n", "parts.led.bin", r"no \[bins.small\] table"),
        ("[parts.led]\nbin = 5\n", "parts.led.bin", r"expected a table \{x_mm, y_mm"),
        ("[parts.led]\nbin = {x_mm = 200.0}\n", "parts.led.bin.y_mm", "Field required"),
        (
            "[parts.led]\nbin = {x_mm = 900.0, y_mm = 0.0}\n",
            "parts.led.bin",
            "out of the arm's reach",
        ),
        (
            "[parts.led]\nbin = {x_mm = 200.0, y_mm = 150.0, z_mm = -60.0}\n",
            "parts.led.bin.z_mm",
            "above arm.table_z_mm",
        ),
        (
            "[parts.led]\nbin = 'far'\n[bins.far]\nx_mm = 20.0\ny_mm = 0.0\n",
            "bins.far",
            "out of the arm's reach",
        ),
        (f"[parts.led]\n{BIN}colour = 'purple'\n", "parts.led.colour", "'#rrggbb' or"),
        (f"[parts.led]\n{BIN}colour = [255, 0]\n", "parts.led.colour", "'#rrggbb' or"),
        (f"[parts.led]\n{BIN}colour = [255, 0, 300]\n", "parts.led.colour", r"each 0\.\.255"),
        (f"[parts.led]\n{BIN}[parts.led]\ncolour = '#ffffff'\n", "parts.led", "declared twice"),
        (f"[parts.led]\n{BIN}[parts.LED]\n{BIN}", "parts.LED", "the same part as parts.led"),
        (f"[parts.' led']\n{BIN}", "parts. led", "without surrounding spaces"),
        (f"[parts.led]\n{BIN}bins = 3\n", "parts.led.bins", "Extra inputs"),
        (
            f"[parts.led]\n{BIN}[parts.led.classic]\nhue = [10, 200]\n",
            "parts.led.classic.hue.1",
            "less than or equal to 179",
        ),
        (
            f"[parts.led]\n{BIN}[parts.led.classic]\nmin_width_px = 9.0\nmax_width_px = 4.0\n",
            "parts.led.classic.max_width_px",
            "must be above min_width_px",
        ),
        (
            f"[parts.led]\n{BIN}[parts.led.classic]\n[parts.fuse]\n{BIN}[parts.fuse.classic]\n",
            "parts.fuse.classic",
            "at most one",
        ),
        (
            f"[parts.led]\n{BIN}[bins.spare]\nx_mm = 200.0\ny_mm = 100.0\n",
            "bins.spare",
            "no part uses this bin",
        ),
        (f"[parts.led]\n{BIN}[job]\nreject_bin = 'nope'\n", "job.reject_bin", "no \\[bins.nope"),
        (
            f"[parts.led]\n{BIN}[job]\nreject_bin = {{x_mm = 200.0, y_mm = 150.0}}\n",
            "job.reject_bin",
            "also the bin of part led",
        ),
        (
            f"[parts.led]\n{BIN}[job]\nreject_bin = {{x_mm = 900.0, y_mm = 0.0}}\n",
            "job.reject_bin",
            "out of the arm's reach",
        ),
    ],
)
def test_refusals_name_the_key(tmp_path: Path, text: str, key: str, expected: str) -> None:
    message = refused(tmp_path, text)
    assert f"cell.toml: key '{key}'" in message, message
    assert re.search(expected, message), message
