"""The arm's geometry is checked when the config is loaded, each refusal naming the key."""

from __future__ import annotations

from pathlib import Path

import pytest

from sorter_gui.config import AppConfig, ConfigError, load_app_config, parse_model
from sorter_gui.domain.arm import ArmLimits


def load(tmp_path: Path, text: str) -> AppConfig:
    path = tmp_path / "sim_cell.toml"
    path.write_text(text)
    return load_app_config(path)


def refusal(tmp_path: Path, text: str) -> str:
    with pytest.raises(ConfigError) as caught:
        load(tmp_path, text)
    return str(caught.value)


def test_the_issue_case_approach_below_the_table(tmp_path: Path) -> None:
    message = refusal(tmp_path, "[arm]\ntable_z_mm = -50\napproach_z_mm = -70\n")
    assert message == (
        "sim_cell.toml: key 'arm.approach_z_mm': must be at least 5 mm above "
        "arm.table_z_mm (-50) (got -70.0)"
    )
    # 5 mm of clearance is the least that passes
    assert load(tmp_path, "[arm]\napproach_z_mm = -45\n").arm.approach_z_mm == -45


@pytest.mark.parametrize(
    ("text", "key", "says"),
    [
        ("[arm]\ntime_scale = inf\n", "arm.time_scale", "finite number"),
        ("[arm]\ntable_z_mm = nan\n", "arm.table_z_mm", "finite number"),
        ("[arm]\ntable_z_mm = -100\n", "arm.table_z_mm", "inside the arm's z range"),
        ("[arm]\napproach_z_mm = 140\n", "arm.jump_height_mm", "would lift to 160"),
        ("[arm.limits]\nmin_z_mm = 200\n", "arm.limits.min_z_mm", "below max_z_mm"),
        ("[arm.limits]\nmax_radius_mm = inf\n", "arm.limits.max_radius_mm", "finite number"),
        ("[bins.drcode]\nx_mm = 500\ny_mm = 0\n", "bins.drcode", "max_radius_mm 320"),
        ("[bins.drcode]\nx_mm = -200\ny_mm = 10\n", "bins.drcode", "base rotation 177.1"),
        ("[bins.drcode]\nx_mm = 200\ny_mm = 0\nz_mm = -60\n", "bins.drcode.z_mm", "above"),
        ("[bins.drcode]\nx_mm = nan\ny_mm = 0\n", "bins.drcode.x_mm", "finite number"),
        ("[bins.drcode]\nx_mm = 200\ny_mm = 0\nz_mm = 140\n", "bins.drcode.z_mm", "lift to 160"),
    ],
)
def test_bad_geometry_names_the_key(tmp_path: Path, text: str, key: str, says: str) -> None:
    message = refusal(tmp_path, text)
    assert message.startswith(f"sim_cell.toml: key '{key}': "), message
    assert says in message and message.count("\n") == 0


def test_bins_are_checked_against_the_configured_limits(tmp_path: Path) -> None:
    text = "[bins.drcode]\nx_mm = 300\ny_mm = 0\n"
    assert load(tmp_path, text).bins["drcode"].x_mm == 300
    message = refusal(tmp_path, "[arm.limits]\nmax_radius_mm = 280\n" + text)
    assert "key 'bins.drcode'" in message and "max_radius_mm 280" in message


def test_arm_limits_section_builds_the_typed_limits(tmp_path: Path) -> None:
    config = load(tmp_path, "[arm.limits]\nmax_radius_mm = 300\nmin_base_deg = -90\n")
    limits = config.arm.limits.build()
    assert isinstance(limits, ArmLimits)
    assert (limits.max_radius_mm, limits.min_base_deg) == (300, -90)
    # everything left out is the DOBOT's
    assert AppConfig().arm.limits.build() == ArmLimits()


def test_unknown_limit_keys_are_errors() -> None:
    with pytest.raises(ConfigError, match=r"key 'arm.limits.max_reach'"):
        parse_model({"arm": {"limits": {"max_reach": 1}}}, AppConfig, "x.toml")
