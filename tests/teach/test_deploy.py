"""Deploying a taught model into the cell's config, refusals, and rolling back."""

from __future__ import annotations

import shutil

import pytest

from sorter_gui import shipped
from sorter_gui.config import DetectorConfig, load_app_config, save_toml
from sorter_gui.domain.catalogue import PAPER_PARTS as CATEGORIES
from sorter_gui.sim.cell_config import sim_config
from sorter_gui.teach import deploy as dp
from sorter_gui.teach.catalogue import TeachCatalogue
from sorter_gui.teach.models import model_parts, recorded_validation

BINS = {
    "stabilivolt": (180.0, -200.0, -20.0),
    "drcode": (230.0, -150.0, -20.0),
    "inductance": (270.0, -100.0, -20.0),
}


@pytest.fixture
def setup(tmp_path):
    run = tmp_path / "runs" / "r1"
    run.mkdir(parents=True)
    shutil.copy(shipped.model_file(), run / "best.pt")
    config = sim_config(tmp_path / "jobs.sqlite")
    path = tmp_path / "cell.toml"
    save_toml(path, config)
    path.write_text("# my cell\n" + path.read_text())
    target = dp.DeployTarget(load_app_config(path), path)
    history = dp.DeployHistory(tmp_path / "deployments.json")
    return run / "best.pt", target, history, tmp_path / "models"


def test_deploy_then_roll_back(setup):
    best, target, history, models = setup
    cat = TeachCatalogue.of(CATEGORIES, BINS)
    parts = model_parts(best)
    assert parts == CATEGORIES
    new = dp.deploy(best, parts, cat, target, models, history, recorded_validation(best))
    saved = load_app_config(target.path)
    assert saved.detector.kind == "diffddet" and saved.detector.model == new.detector.model
    assert (
        saved.detector.model.parent == models
        and saved.detector.model.read_bytes() == best.read_bytes()
    )
    # the model's parts are the cell's [parts] now, with the taught colours and bins
    assert tuple(saved.parts) == CATEGORIES
    assert saved.parts["drcode"].bin.x_mm == 230.0 and saved.parts["drcode"].rgb == cat.rgb(
        "drcode"
    )
    text = target.path.read_text()
    assert text.startswith("# my cell")  # the user's file, comments kept
    assert "[parts.drcode]" in text and "bin = {x_mm = 230.0" in text
    assert history.entries()[0]["previous"]["kind"] == "classic"
    best.unlink()  # the run may go: the cell has its own copy
    back = dp.rollback(dp.DeployTarget(saved, target.path), history)
    assert back.detector.kind == "classic" and back.bins == {} and back.parts == {}
    again = load_app_config(target.path)
    assert again.detector.kind == "classic" and again.bins == {} and again.parts == {}
    assert history.entries() == []
    with pytest.raises(dp.DeployError, match="nothing to roll back"):
        dp.rollback(dp.DeployTarget(again, target.path), history)


def test_refusals(setup):
    best, target, history, models = setup
    no_bin = TeachCatalogue.of(CATEGORIES, {"drcode": BINS["drcode"]})
    with pytest.raises(dp.DeployError, match="stabilivolt, inductance have no bin"):
        dp.deploy(best, CATEGORIES, no_bin, target, models, history, 0.9)
    far = TeachCatalogue.of(CATEGORIES, {**BINS, "drcode": (900.0, 0.0, -20.0)})
    with pytest.raises(dp.DeployError, match="reach"):
        dp.check_deployable(CATEGORIES, far, 0.9, target.config)
    # any parts the cell has bins for; the simulated camera must be able to draw them
    cat = TeachCatalogue.of([*CATEGORIES, "led"], {**BINS, "led": (200.0, 100.0, -20.0)})
    dp.check_deployable([*CATEGORIES, "led"], cat, 0.9, target.config)
    nails = cat.added("nails", bin_mm=(200.0, 60.0, -20.0))
    with pytest.raises(dp.DeployError, match="simulated cell cannot draw nails"):
        dp.check_deployable([*CATEGORIES, "nails"], nails, 0.9, target.config)
    strict = target.config.model_copy(update={"detector": DetectorConfig(min_map50=0.5)})
    with pytest.raises(dp.DeployError, match=r"below detector\.min_map50"):
        dp.check_deployable(CATEGORIES, TeachCatalogue.of(CATEGORIES, BINS), 0.3, strict)
    with pytest.raises(dp.DeployError, match="config file"):
        dp.deploy(
            best,
            CATEGORIES,
            TeachCatalogue.of(CATEGORIES, BINS),
            dp.DeployTarget(target.config, None),
            models,
            history,
            0.9,
        )
    assert not models.exists() and history.entries() == []  # nothing half-done
    assert load_app_config(target.path).detector.kind == "classic"


def test_a_shared_bin_and_a_parts_rule_are_kept(setup, tmp_path):
    """The cell's [parts] as the engineer wrote them: what the deployment does not change
    stays as it was (a shared bin by name, the classical rule), a moved bin is written in
    place."""
    best, target, history, models = setup
    text = target.path.read_text() + (
        '\n[parts.stabilivolt]\nbin = "small"\n[parts.drcode]\nbin = "small"\n'
        "[parts.drcode.classic]\nmin_width_px = 20.0\n"
        "[parts.inductance]\nbin = {x_mm = 270.0, y_mm = -100.0}\n"
        "[bins.small]\nx_mm = 230.0\ny_mm = -150.0\n"
    )
    target.path.write_text(text)
    config = load_app_config(target.path)
    cat = TeachCatalogue.of(
        CATEGORIES,
        {
            "stabilivolt": (230.0, -150.0, -20.0),  # still the shared bin
            "drcode": (200.0, -150.0, -20.0),  # moved
            "inductance": (270.0, -100.0, -20.0),
        },
    )
    dp.deploy(best, CATEGORIES, cat, dp.DeployTarget(config, target.path), models, history, 0.9)
    saved = load_app_config(target.path)
    assert saved.parts["stabilivolt"].bin == "small" and "small" in saved.bins
    assert saved.parts["drcode"].bin.x_mm == 200.0
    assert saved.parts["drcode"].classic.min_width_px == 20.0
