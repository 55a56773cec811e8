"""A camera bumped mid-job on the simulated cell: the job notices it on the next look, before
any pick from that look, and pauses with the measured shift; accepted, the mapping is corrected
and no grasp lands astray. With the check off the same bump sends grasps astray (so the test
can fail). The bump here is 25 px (3.6 mm): beyond the sim's 3 mm astray line."""

from __future__ import annotations

import json
import re
import subprocess
import sys
import threading
from dataclasses import replace

import numpy as np
import pytest

from sorter_gui.calibration.mapping import PlanarMapping
from sorter_gui.cell.backends import CellParts, build_cell
from sorter_gui.cell.job import SortJob
from sorter_gui.cell.job_cli import DirectArm, direct_capture, headless
from sorter_gui.cell.job_settings import JobSettings
from sorter_gui.cell.planner_service import plan_function
from sorter_gui.cell.records import JobRecords
from sorter_gui.config import save_toml
from sorter_gui.domain.states import JobEventKind, JobState, PickStatus
from sorter_gui.sim.cell_config import job_budget_s, sim_config

MOVED = re.compile(r"camera moved 2\d\.\d px \(3\.\d mm\) since calibration \(\d of 6 fiducials\)")


class Watch:
    """What the job reported, with the simulated camera's true shift at each look."""

    def __init__(self, parts: CellParts) -> None:
        self.world = parts.world
        self.states: list[tuple[JobState, str]] = []
        self.looks: list[tuple[tuple[float, float], bool]] = []  # true shift, check tripped
        self.picks_after_bumped_look = 0
        self.changed = threading.Condition()

    def state_changed(self, state, reason):  # type: ignore[no-untyped-def]
        with self.changed:
            self.states.append((state, reason))
            self.changed.notify_all()

    def drift_checked(self, frame, reading):  # type: ignore[no-untyped-def]
        with self.changed:
            self.looks.append((self.world.camera_shift_px(), reading.moved))

    def pick_changed(self, outcome):  # type: ignore[no-untyped-def]
        bumped_look = any(shift != (0.0, 0.0) for shift, _ in self.looks)
        if outcome.status == PickStatus.PICKING and bumped_look and not self.accepted:
            self.picks_after_bumped_look += 1

    accepted = False

    def paused_for_drift(self) -> bool:
        return bool(self.states) and self.states[-1][0] is JobState.PAUSED

    def wait_for(self, condition, timeout_s: float) -> None:  # type: ignore[no-untyped-def]
        with self.changed:
            assert self.changed.wait_for(condition, timeout_s), "timed out"


@pytest.fixture
def table() -> str:
    """The kind table plus the bump: a grasp astray is then the bump's, not a phantom the
    classical detector sees on a hostile surface (hostile frames: calibration/test_drift.py)."""
    return "apart"


@pytest.fixture
def bumped(config) -> CellParts:  # type: ignore[no-untyped-def]
    cfg = config.model_copy(
        update={
            "sim": config.sim.model_copy(update={"seed": 1, "bump_px": 25.0, "bump_at_pick": 2}),
            "arm": config.arm.model_copy(update={"time_scale": 0.02}),
        }
    )
    return build_cell(cfg)


def start(parts: CellParts, watch: Watch, records=None, **settings):  # type: ignore[no-untyped-def]
    parts.camera.open()
    parts.arm.connect()
    job = SortJob(
        replace(parts.job_settings(), retry_interval_s=0.05, **settings),
        capture=direct_capture(parts.camera),
        detect=parts.detector.detect,
        plan_fn=plan_function(parts.config.planner),
        arm=DirectArm(parts.arm),
        listener=watch,
        records=records,
    )
    done: dict = {}
    thread = threading.Thread(target=lambda: done.update(job.run()), name="drift-job")
    thread.start()
    return job, thread, done


def finish(parts: CellParts, thread: threading.Thread, budget: float) -> None:
    thread.join(budget)
    parts.arm.close()
    parts.camera.close()
    assert not thread.is_alive()


def test_a_bumped_camera_pauses_the_job_before_the_next_pick_and_accept_corrects(
    bumped: CellParts, tmp_path
) -> None:
    budget = job_budget_s(bumped.arm, bumped.config, 6)
    watch = Watch(bumped)
    records = JobRecords(tmp_path / "drift.sqlite")
    job, thread, summary = start(bumped, watch, records)
    try:
        watch.wait_for(watch.paused_for_drift, budget)
        _, reason = watch.states[-1]
        assert MOVED.match(reason) and reason.endswith("recalibrate, or accept the shift")
        assert job.drift.pending is not None
        # paused on the first look after the bump, and no pick was made from it
        assert [tripped for shift, tripped in watch.looks if shift != (0.0, 0.0)] == [True]
        assert not any(tripped for shift, tripped in watch.looks if shift == (0.0, 0.0))
        assert watch.picks_after_bumped_look == 0
        # resumed without accepting: the job looks again, and the camera is still off
        looks = len(watch.looks)
        job.resume()
        watch.wait_for(lambda: len(watch.looks) > looks and watch.paused_for_drift(), budget)
        watch.accepted = True
        job.drift.accept()
    finally:
        finish(bumped, thread, budget)
    assert summary["state"] == "done" and summary["reason"] == "table clear", summary
    assert bumped.world.sim_truth()["grasps"]["astray"] == 0
    events = summary["drift"]["events"]
    assert [e["action"] for e in events] == [
        "resumed without accepting: looking again",
        "accepted by operator: mapping corrected",
    ]
    assert 24.0 < events[-1]["shift_px"] < 26.0 and summary["drift"]["moved"] == 2
    notes = [
        e["text"] for e in records.events(summary["job_id"]) if e["kind"] == JobEventKind.DRIFT
    ]
    assert len(notes) == 2 and "accepted by operator" in notes[-1]
    records.close()


def test_unchecked_the_same_bump_sends_grasps_astray(bumped: CellParts) -> None:
    watch = Watch(bumped)
    _, thread, summary = start(bumped, watch, drift=None)
    finish(bumped, thread, job_budget_s(bumped.arm, bumped.config, 6))
    assert summary["drift"] == {"checked": False}
    assert bumped.world.sim_truth()["grasps"]["astray"] >= 2


def test_accept_on_its_own_corrects_at_once(bumped: CellParts) -> None:
    watch = Watch(bumped)
    _, thread, summary = start(bumped, watch, on_drift="accept")
    finish(bumped, thread, job_budget_s(bumped.arm, bumped.config, 6))
    assert summary["state"] == "done" and summary["reason"] == "table clear", summary
    assert bumped.world.sim_truth()["grasps"]["astray"] == 0
    assert not any(state is JobState.PAUSED for state, _ in watch.states)
    (event,) = summary["drift"]["events"]
    assert event["action"] == "accepted automatically: mapping corrected"
    assert summary["drift"]["looks"] >= 2 and summary["drift"]["ms_max"] < 1000


def test_stop_faults_the_job_before_a_pick_from_the_bumped_look(bumped: CellParts) -> None:
    watch = Watch(bumped)
    _, thread, summary = start(bumped, watch, on_drift="stop")
    finish(bumped, thread, job_budget_s(bumped.arm, bumped.config, 6))
    assert summary["state"] == "faulted"
    assert summary["reason"].startswith("CameraMoved: camera moved 2")
    assert summary["reason"].endswith("recalibrate, then resume the job")
    assert watch.picks_after_bumped_look == 0
    assert bumped.world.sim_truth()["grasps"]["astray"] == 0


def test_the_fiducials_are_never_picked(parts: CellParts) -> None:
    """Both detectors see the printed marks as objects; the job drops them."""
    seen = parts.detector.detect(parts.camera.render())
    marks = parts.job_settings().drift.fiducials_mm  # type: ignore[union-attr]
    centres = [parts.mapping.pixel_to_table([d.center])[0] for d in seen]
    assert sum(min(abs(c[0] - m[0]) + abs(c[1] - m[1]) for m in marks) < 6 for c in centres) >= 3
    watch = Watch(parts)
    _, thread, summary = start(parts, watch)
    finish(parts, thread, job_budget_s(parts.arm, parts.config, 6))
    assert summary["state"] == "done" and summary["reason"] == "table clear", summary
    assert summary["parts_found"] == 6 and summary["drift"]["moved"] == 0


def test_sorter_job_accepts_on_the_flag_and_reports_the_event_in_json(tmp_path) -> None:  # type: ignore[no-untyped-def]
    config = sim_config(tmp_path / "jobs.sqlite", parts=4, time_scale=0.02, seed=1, table="apart")
    bump = {"bump_px": 25.0, "bump_at_pick": 1}
    path = tmp_path / "cell.toml"
    save_toml(path, config.model_copy(update={"sim": config.sim.model_copy(update=bump)}))
    cli = [sys.executable, "-m", "sorter_gui.cell.job_cli", "--config", str(path), "--json"]
    proc = subprocess.run(
        [*cli, "--on-drift", "accept"], capture_output=True, text=True, timeout=120
    )
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(proc.stdout.strip().splitlines()[-1])
    (event,) = summary["drift"]["events"]
    assert event["action"] == "accepted automatically: mapping corrected"
    assert 24.0 < event["shift_px"] < 26.0 and len(event["fiducials_seen"]) >= 2
    assert re.search(r"frame \d+: camera moved 2\d\.\d px", proc.stderr)  # the progress line


def test_with_no_operator_a_pause_stops_the_job() -> None:
    settings = JobSettings(mapping=PlanarMapping(np.eye(3)), bins={}, grip_z_mm=0.0,
                           approach_z_mm=0.0, dwell_s=0.0)  # fmt: skip
    assert headless(settings).on_drift == "stop"
    assert headless(replace(settings, on_drift="accept")).on_drift == "accept"
