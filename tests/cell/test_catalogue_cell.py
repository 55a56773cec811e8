"""Parts catalogues of 1, 3 and 7 parts end to end on the simulated cell: ``[parts]`` in the
config file → a detector of those parts → a job that drops every part into its own bin (or the
shared one), and the part the job gives up on into the reject bin.

1 part: the classical detector with the part's rule from the config (a rule without
conditions: every region is a resistor). 3 parts: the paper's, with the classical detector's
default rules, two sharing a bin by name. 7 parts: a DiffDDet model fine-tuned a few iterations
by ``sorter-train --init`` on a synthetic dataset of those parts (in another class order than
the config's); a few iterations cannot find parts, so the job reads the simulated camera's
ground truth in the model's class order, which tests the names, bins and order, not the model.
In every case the first look's angle of one part is turned 60° off, so its grasp misses; with no
retry round left, the job gives up on it and the reject round drops it into the reject bin.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from sorter_gui.cell.backends import CellParts, build_cell
from sorter_gui.cell.job import SortJob
from sorter_gui.cell.job_cli import DirectArm, direct_capture
from sorter_gui.cell.planner_service import plan_function
from sorter_gui.cell.records import JobRecords
from sorter_gui.config import load_app_config
from sorter_gui.sim.looks import LOOK_NAMES
from sorter_gui.vision.classic import ClassicDetector
from sorter_gui.vision.detection import Detection

SEVEN = (
    "resistor",
    "ceramic_capacitor",
    "electrolytic_capacitor",
    "to92_transistor",
    "led",
    "fuse",
    "dip_ic",
)
# drop points beside the camera's view (x 145..298, y -93..93 mm), 55 mm apart
PLACES = [(60.0, 160.0), (115.0, 160.0), (170.0, 160.0), (225.0, 165.0)]
PLACES += [(60.0, -160.0), (115.0, -160.0), (170.0, -160.0), (225.0, -165.0)]

CELL = """
[camera]
backend = "sim"
fps = 25.0

[arm]
backend = "sim"
time_scale = 0.05

[detector]
{detector}

[sim]
seed = {seed}
parts = {parts}
# the kind table: every case ends with the table clear and one part in the reject bin
table = "apart"

[job]
max_retries = 0
records = "jobs.sqlite"
reject_bin = {reject}
"""


def inline(place: tuple[float, float]) -> str:
    return f"{{x_mm = {place[0]}, y_mm = {place[1]}}}"


def one_part_config() -> str:
    head = CELL.format(detector='kind = "classic"', seed=1, parts=5, reject=inline(PLACES[7]))
    return (
        head
        + f"""
[parts.resistor]
colour = "#c8a060"
bin = {inline(PLACES[0])}
[parts.resistor.classic]   # no condition: every region the detector finds is a resistor
"""
    )


def three_part_config() -> str:
    head = CELL.format(detector='kind = "classic"', seed=2, parts=6, reject='"reject"')
    return (
        head
        + f"""
[parts.stabilivolt]
bin = {inline(PLACES[0])}

[parts.drcode]
colour = [0, 200, 255]
bin = "small"

[parts.inductance]
bin = "small"

[bins.small]
x_mm = {PLACES[1][0]}
y_mm = {PLACES[1][1]}

[bins.reject]
x_mm = {PLACES[7][0]}
y_mm = {PLACES[7][1]}
z_mm = -15.0
"""
    )


def seven_part_config(model: Path) -> str:
    head = CELL.format(
        detector=f'model = "{model}"\nscore_threshold = 0.5',
        seed=3,
        parts=10,
        reject=inline(PLACES[7]),
    )
    tables = []
    for i, name in enumerate(SEVEN):
        place = PLACES[i] if name != "fuse" else PLACES[SEVEN.index("led")]  # shares led's
        tables.append(f"[parts.{name}]\nbin = {inline(place)}\n")
    return head + "\n" + "\n".join(tables)


@pytest.fixture(scope="module")
def seven_part_model(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A tiny network fine-tuned from a base model by ``sorter-train --init`` on a synthetic
    dataset of the seven parts, listed in the reverse of the config's order."""
    import torch

    from sorter_gui.vision import dataset_cli
    from sorter_gui.vision.diffddet.checkpoint import save_checkpoint
    from sorter_gui.vision.diffddet.config import ModelConfig
    from sorter_gui.vision.diffddet.model import DiffDDet
    from sorter_gui.vision.diffddet.train_cli import main as train

    root = tmp_path_factory.mktemp("seven")
    data = root / "data"
    args = ["synth", "--images", "2", "--width", "128", "--height", "96", "--workers", "1"]
    assert dataset_cli.main([*args, "--out", str(data), "--parts", *SEVEN[::-1]]) == 0
    cfg = ModelConfig(
        input_width=96,
        input_height=64,
        widths=(8, 8, 16, 16),
        stem_width=8,
        layers=(1, 1, 1, 1),
        hidden_dim=16,
        num_heads=2,
        dim_feedforward=32,
        dim_dynamic=4,
        num_stages=2,
        num_proposals=8,
    )
    torch.manual_seed(0)
    base = save_checkpoint(root / "base.pt", DiffDDet(cfg), {})
    (root / "train.toml").write_text(
        "[train]\niterations = 2\nbatch_size = 1\nwarmup_iterations = 1\ncheckpoint_every = 2\n"
        "val_every = 2\nval_images = 1\nlog_every = 1\nthreads = 1\n"
    )
    run = root / "run"
    common = ["--data", str(data), "--val", str(data), "--init", str(base), "--no-progress"]
    assert train([*common, "--config", str(root / "train.toml"), "--out", str(run)]) == 0
    return run / "best.pt"


class GivesUpOnOne:
    """The cell's detector, except that the first look sees one part's angle 60° off (its
    grasp misses). ``truth``: read the simulated camera's ground truth instead, in the
    detector's class order. ``given_up``: the id of the part the first look got wrong."""

    def __init__(self, cell: CellParts, truth: bool = False) -> None:
        self.cell = cell
        self.truth = truth
        self.calls = 0
        self.given_up: str | None = None

    def detect(self, image: np.ndarray) -> list[Detection]:
        self.calls += 1
        found = self._truth() if self.truth else self.cell.detector.detect(image)
        if self.calls == 1 and found:
            first = found[0]
            found[0] = Detection(
                first.box_xyxy,
                first.category,
                first.direction,
                first.score,
                first.angle_deg + 60.0,
                first.angle_confidence,
            )
            self.given_up = self._part_at(first)
        return found

    def _truth(self) -> list[Detection]:
        names = self.cell.detector.part_names
        out = []
        for lab in self.cell.camera.annotations():
            x, y, w, h = lab.bbox_xywh
            category = names.index(LOOK_NAMES[lab.category])
            out.append(Detection((x, y, x + w, y + h), category, lab.direction, 0.9, lab.angle_deg))
        return out

    def _part_at(self, det: Detection) -> str:
        x, y = self.cell.mapping.pixel_to_table([det.center])[0]
        part = min(self.cell.world.parts, key=lambda p: math.hypot(p.x_mm - x, p.y_mm - y))
        return part.id


def run_job(cell: CellParts, detector: GivesUpOnOne, records: JobRecords | None = None) -> dict:
    cell.camera.open()
    cell.arm.connect()
    try:
        # the grasp room is not judged: the wrongly seen angle must reach the arm and miss
        return SortJob(
            replace(cell.job_settings(), room=None),
            capture=direct_capture(cell.camera),
            detect=detector.detect,
            plan_fn=plan_function(cell.config.planner),
            arm=DirectArm(cell.arm),
            records=records,
        ).run()
    finally:
        cell.arm.close()
        cell.camera.close()


def check_sorted(cell: CellParts, summary: dict, given_up: str | None, before: Counter) -> None:
    world, parts = cell.world, cell.parts
    assert parts is not None and given_up is not None
    assert world.parts == (), summary
    assert summary["state"] == "done" and summary["reason"].startswith("table clear"), summary
    assert summary["rejected"] == 1
    assert set(summary["per_category"]) == set(parts.names)
    contents = world.bin_contents
    assert [p.id for p in contents[parts.reject_name]] == [given_up]
    for bin_name in parts.bin_points():
        if bin_name == parts.reject_name:
            continue
        held = {p.category_name for p in contents[bin_name]}
        assert held <= set(parts.parts_in(bin_name)), (bin_name, held)
    sorted_now = Counter(p.category_name for items in contents.values() for p in items)
    assert sorted_now == before  # every part of the table is in a bin


def test_a_one_part_catalogue_with_its_classical_rule(tmp_path: Path) -> None:
    path = tmp_path / "cell.toml"
    path.write_text(one_part_config())
    cell = build_cell(load_app_config(path))
    assert isinstance(cell.detector, ClassicDetector)
    assert cell.detector.part_names == ("resistor",) == cell.catalogue.names
    assert cell.catalogue.rgb("resistor") == (0xC8, 0xA0, 0x60)
    assert cell.world.part_names == ("resistor",)
    assert {p.category_name for p in cell.world.parts} == {"resistor"}
    assert set(cell.world.bins) == {"resistor", "reject"}
    before = Counter(p.category_name for p in cell.world.parts)
    detector = GivesUpOnOne(cell)
    records = JobRecords(tmp_path / "jobs.sqlite")
    summary = run_job(cell, detector, records)
    check_sorted(cell, summary, detector.given_up, before)
    assert summary["per_category"]["resistor"]["rejected"] == 1
    # the record says which round went to the reject bin
    (job_id,) = records.job_ids()
    rejected = [e["text"] for e in records.events(job_id) if e["kind"] == "rejected"]
    assert rejected == ["round 1: 1 part(s) given up, into the reject bin"]
    assert [p.status for p in records.picks(job_id) if p.round == 1] == ["done"]


def test_the_papers_three_parts_two_sharing_a_bin(tmp_path: Path) -> None:
    path = tmp_path / "cell.toml"
    path.write_text(three_part_config())
    cell = build_cell(load_app_config(path))
    assert cell.detector.part_names == ("stabilivolt", "drcode", "inductance")
    assert cell.bins["drcode"] == cell.bins["inductance"] == (PLACES[1][0], PLACES[1][1], -20.0)
    assert cell.parts.parts_in("small") == ("drcode", "inductance")
    assert cell.parts.reject == (PLACES[7][0], PLACES[7][1], -15.0)
    assert cell.job_settings().reject_bin == cell.parts.reject
    assert set(cell.world.bins) == {"stabilivolt", "small", "reject"}
    before = Counter(p.category_name for p in cell.world.parts)
    assert len(before) == 3  # every part on the table
    detector = GivesUpOnOne(cell)
    summary = run_job(cell, detector)
    check_sorted(cell, summary, detector.given_up, before)


def test_seven_parts_with_a_fine_tuned_model(tmp_path: Path, seven_part_model: Path) -> None:
    from sorter_gui.vision.diffddet import DiffDDetDetector, read_catalogue

    assert read_catalogue(seven_part_model).parts == SEVEN[::-1]
    path = tmp_path / "cell.toml"
    path.write_text(seven_part_config(seven_part_model))
    config = load_app_config(path)
    assert config.part_names == SEVEN
    cell = build_cell(config)
    assert isinstance(cell.detector, DiffDDetDetector)
    # the model's class order rules the indices; names and bins follow by name
    assert cell.catalogue.names == SEVEN[::-1] == cell.job_settings().part_names
    assert cell.bins["fuse"] == cell.bins["led"] and cell.parts.bin_names["led"] == "fuse"
    assert len(cell.parts.bin_points()) == 7  # six bins of their own, one shared, the reject
    cell.camera.open()
    try:
        frame = cell.camera.grab().image
    finally:
        cell.camera.close()
    for det in cell.detector.detect(frame):  # the model runs on the cell's frames
        assert cell.catalogue.name(det.category) in SEVEN
    before = Counter(p.category_name for p in cell.world.parts)
    assert set(before) <= set(SEVEN) and len(before) >= 4
    detector = GivesUpOnOne(cell, truth=True)
    summary = run_job(cell, detector)
    check_sorted(cell, summary, detector.given_up, before)


def test_a_deployed_model_with_a_new_part_sorts_it(tmp_path: Path, qapp) -> None:
    """Teach's deployment on a running cell: the model's parts become the cell's [parts] (the
    new part's bin with them), the running cell switches to them, and a job on the next
    table sorts the new part into its bin."""
    import torch

    from sorter_gui.cell.services import make_services
    from sorter_gui.domain.catalogue import PAPER_PARTS
    from sorter_gui.teach import deploy as dp
    from sorter_gui.teach.catalogue import TeachCatalogue
    from sorter_gui.teach.models import model_parts
    from sorter_gui.vision.diffddet.checkpoint import save_checkpoint
    from sorter_gui.vision.diffddet.config import ModelConfig
    from sorter_gui.vision.diffddet.model import DiffDDet

    path = tmp_path / "cell.toml"
    path.write_text(
        "# the cell\n"
        + CELL.format(detector='kind = "classic"', seed=4, parts=8, reject='"rej"')
        + f"[bins.rej]\nx_mm = {PLACES[7][0]}\ny_mm = {PLACES[7][1]}\n"
    )
    cell = build_cell(load_app_config(path))
    services = make_services(cell, path)
    try:
        assert cell.catalogue.names == PAPER_PARTS
        taught = (*PAPER_PARTS, "led")
        torch.manual_seed(0)
        cfg = ModelConfig(input_width=64, input_height=64, parts=taught)
        best = save_checkpoint(tmp_path / "run" / "best.pt", DiffDDet(cfg), {})
        bins = {**cell.bins, "led": (PLACES[4][0], PLACES[4][1], -20.0)}
        catalogue = TeachCatalogue.of(taught, bins)
        target = dp.DeployTarget(cell.config, path)
        history = dp.DeployHistory(tmp_path / "deployments.json")
        new = dp.deploy(
            best, model_parts(best), catalogue, target, tmp_path / "models", history, None
        )
        assert load_app_config(path).part_names == taught
        assert path.read_text().startswith("# the cell") and "[parts.led]" in path.read_text()
        services.apply_config(new)
        assert cell.detector.part_names == taught and cell.catalogue.names == taught
        assert cell.bins["led"] == bins["led"] and cell.world.part_names == taught
        cell.world.reset(seed=11, parts=8)  # the engineer puts the new parts on the table
        before = Counter(p.category_name for p in cell.world.parts)
        assert before["led"] >= 1
        detector = GivesUpOnOne(cell, truth=True)
        summary = run_job(cell, detector)
        check_sorted(cell, summary, detector.given_up, before)
        assert summary["per_category"]["led"]["done"] >= 1
    finally:
        services.shutdown()
