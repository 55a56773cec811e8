"""Backends are plugins: a package installed beside sorter_gui adds an arm by name, and the
cell runs a job with it; a name no package provides is refused naming the installed ones."""

from __future__ import annotations

import sys
import textwrap

import pytest
from support import run_sort_job

from sorter_gui import plugins
from sorter_gui.cell.backends import build_cell
from sorter_gui.config import ArmConfig, ConfigError, parse_model
from sorter_gui.config.app import AppConfig
from sorter_gui.hardware.backend import arm_backend

PLUGIN = """
from sorter_gui.hardware.backend import ArmBackend
from sorter_gui.sim import backend as sim_backend

PICKS = []


def create(config, context):
    arm = sim_backend.create_arm(config, context)
    pick_and_place = arm.pick_and_place

    def counted(pick, drop, params=None, **kw):
        PICKS.append(pick)
        return pick_and_place(pick, drop, params, **kw)

    arm.pick_and_place = counted
    arm.name = "counting-arm"
    return arm


BACKEND = ArmBackend(
    create=create,
    table=sim_backend.make_table,
    default_bins=sim_backend.ARM.default_bins,
    live_poses=True,
)
"""


@pytest.fixture
def counting_arm(tmp_path, monkeypatch):
    """A throwaway package, installed as pip would: its module and its dist-info folder."""
    (tmp_path / "counting_arm.py").write_text(PLUGIN)
    dist = tmp_path / "counting_arm-0.1.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: counting-arm\nVersion: 0.1\n")
    (dist / "entry_points.txt").write_text(
        textwrap.dedent("""\
            [sorter_gui.arms]
            counting = counting_arm:BACKEND
        """)
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    import counting_arm

    yield counting_arm
    monkeypatch.delitem(sys.modules, "counting_arm")


@pytest.mark.parametrize("table", ["apart"])  # the kind table: the plugin arm clears it
def test_an_installed_arm_plugin_runs_a_job(counting_arm, config):
    assert "counting" in plugins.installed(plugins.ARM)
    assert arm_backend("counting") is counting_arm.BACKEND
    chosen = config.model_copy(
        update={"arm": ArmConfig(backend="counting", time_scale=config.arm.time_scale)}
    )
    parts = build_cell(chosen)
    assert parts.arm.name == "counting-arm" and parts.pose_feed is not None
    on_table = len(parts.world.parts)
    summary = run_sort_job(parts, parts.detector.detect)
    assert summary["state"] == "done" and parts.world.parts == ()
    assert len(counting_arm.PICKS) >= on_table > 0


def test_an_unknown_backend_is_refused_naming_the_installed_ones():
    with pytest.raises(ConfigError) as found:
        parse_model({"arm": {"backend": "ur5"}}, AppConfig, "cell.toml")
    message = str(found.value)
    assert "arm.backend" in message and "'ur5'" in message
    assert "dobot, sim" in message and "sorter_gui.arms" in message
    with pytest.raises(plugins.UnknownBackendError) as unknown:
        plugins.load(plugins.CAMERA, "webcam")
    assert str(unknown.value).startswith("camera.backend: no backend 'webcam' is installed")
    assert "basler, folder, sim" in str(unknown.value)
    with pytest.raises(ConfigError, match=r"detector\.kind.*'yolo'.*classic, diffddet"):
        parse_model({"detector": {"kind": "yolo"}}, AppConfig, "cell.toml")
