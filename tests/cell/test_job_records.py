"""The job's records under faults, on the real simulated cell with a real SQLite file: every
attempt on record before the arm moves, a locked database pausing the job without losing a
pick, e-stop at any moment, detector / planner / camera faults, and resuming."""

from __future__ import annotations

import math
import sqlite3
import threading
from collections import Counter
from dataclasses import replace

import pytest
from support import UnpluggableCamera, records_locked

from sorter_gui.cell.job import JobState, SortJob
from sorter_gui.cell.job_cli import DirectArm, direct_capture
from sorter_gui.cell.planner_service import plan_function
from sorter_gui.cell.records import JobRecords
from sorter_gui.domain.arm import PickParams, Pose
from sorter_gui.domain.states import FINAL_STATUSES
from sorter_gui.sim.cell_config import job_budget_s, pick_seconds


class Watch:
    """Job events, with thread events for the moments a test waits for."""

    def __init__(self) -> None:
        self.states: list[tuple[JobState, str]] = []
        self.outcomes: list[str] = []
        self.picked = threading.Event()
        self.picking = threading.Event()
        self.records_paused = threading.Event()
        self.camera_paused = threading.Event()
        self.entered: dict[JobState, threading.Event] = {s: threading.Event() for s in JobState}

    def state_changed(self, state, reason):
        self.states.append((state, reason))
        self.entered[state].set()
        if state == JobState.PAUSED and reason.startswith("records"):
            self.records_paused.set()
        if state == JobState.PAUSED and reason.startswith("camera"):
            self.camera_paused.set()

    def pick_changed(self, outcome):
        self.outcomes.append(outcome.status)
        if outcome.status == "picking":
            self.picking.set()
        if outcome.status == "picked":
            self.picked.set()


def make_job(cell, events, records=None, *, arm=None, capture=None, detect=None, plan=None, **kw):
    settings = replace(cell.job_settings(), retry_interval_s=0.05, **kw)
    return SortJob(
        settings,
        capture=capture or direct_capture(cell.camera),
        detect=detect or cell.detector.detect,
        plan_fn=plan or plan_function(cell.config.planner),
        arm=arm or DirectArm(cell.arm),
        listener=events,
        records=records,
    )


def resumed_job(cell, records, job_id):
    settings = replace(cell.job_settings(), retry_interval_s=0.05)
    return SortJob(
        settings,
        direct_capture(cell.camera),
        cell.detector.detect,
        plan_function(cell.config.planner),
        DirectArm(cell.arm),
        Watch(),
        records,
        resume=job_id,
    )


def start(job) -> tuple[threading.Thread, dict]:
    result: dict = {}
    runner = threading.Thread(target=lambda: result.update(job.run()), name="test-job")
    runner.start()
    return runner, result


@pytest.fixture
def table() -> str:
    """The kind table: these tests count every pick of a job that clears the table."""
    return "apart"


@pytest.fixture
def cell(parts):
    parts.camera.open()
    parts.arm.connect()
    yield parts
    parts.arm.close()
    parts.camera.close()


@pytest.fixture
def records(config):
    r = JobRecords(config.job.records, busy_timeout_s=0.2)
    yield r
    r.close()


def statuses(path, job_id) -> list[str]:
    with sqlite3.connect(path) as conn:
        rows = conn.execute(
            "SELECT status FROM picks WHERE job_id = ? ORDER BY session, round, seq", (job_id,)
        )
        return [r[0] for r in rows]


def parts_accounted(world) -> int:
    return len(world.parts) + (world.held is not None) + sum(world.bin_counts.values())


class Witness(DirectArm):
    """Reads the records file from its own connection as each motion starts."""

    def __init__(self, arm, path) -> None:
        super().__init__(arm)
        self.path = path
        self.seen: list[list[str]] = []

    def pick_and_place(self, pick: Pose, drop: Pose, params: PickParams) -> None:
        with sqlite3.connect(self.path) as conn:
            rows = conn.execute(
                "SELECT status FROM picks WHERE abs(x_mm - ?) < 0.01 AND abs(y_mm - ?) < 0.01",
                (pick.x, pick.y),
            )
            self.seen.append([r[0] for r in rows])
        super().pick_and_place(pick, drop, params)


def test_each_attempt_is_on_record_before_the_arm_moves(cell, config, records):
    arm = Witness(cell.arm, config.job.records)
    summary = make_job(cell, Watch(), records, arm=arm).run()
    assert summary["state"] == "done" and cell.world.parts == ()
    assert arm.seen and all(seen == ["picking"] for seen in arm.seen)
    assert statuses(config.job.records, summary["job_id"]) == ["done"] * len(arm.seen)
    rounds = records.rounds(summary["job_id"])
    assert [(r.round, r.kind) for r in rounds] == [(0, "detect"), (1, "verify")]
    assert len(rounds[0].detections) == len(arm.seen) and rounds[1].detections == []
    image = records.round_image(summary["job_id"], 0, 0)
    assert image is not None and image[:2] == b"\xff\xd8"  # the frame, as JPEG


def test_a_locked_database_pauses_the_job_before_the_next_motion_and_loses_nothing(
    cell, config, records
):
    world = cell.world
    n = len(world.parts)
    events = Watch()
    job = make_job(cell, events, records)
    runner, result = start(job)
    assert events.picked.wait(job_budget_s(cell.arm, config, 1))
    with records_locked(config.job.records):  # a database tool starts a long write
        assert events.records_paused.wait(2 * pick_seconds(cell.arm, config) + 10)
        assert "locked by another program" in job.reason and "none lost" in job.reason
        on_table = len(world.parts)
        runner.join(2 * pick_seconds(cell.arm, config))  # two picks' time: nothing moves
        assert runner.is_alive() and len(world.parts) == on_table
        assert job.records_pending >= 1
    runner.join(job_budget_s(cell.arm, config, n))
    assert not runner.is_alive()
    assert result["state"] == "done" and world.parts == ()
    assert result["job_picks"] == {"done": n}
    assert statuses(config.job.records, result["job_id"]) == ["done"] * n
    assert records.job(result["job_id"])["state"] == "done"
    assert not records.pending_path.exists()


def test_stopped_while_the_database_is_locked_the_outcomes_wait_in_the_journal(
    cell, config, records
):
    events = Watch()
    job = make_job(cell, events, records)
    runner, result = start(job)
    assert events.picked.wait(job_budget_s(cell.arm, config, 1))
    with records_locked(config.job.records):
        assert events.records_paused.wait(2 * pick_seconds(cell.arm, config) + 10)
        job.stop()
        runner.join(10)
        assert not runner.is_alive()
        assert result["state"] == "stopped" and result["records_unwritten"] >= 1
        assert records.pending_path.is_file()
    moved = sum(cell.world.bin_counts.values())
    again = JobRecords(config.job.records)  # the next start writes what was kept
    job_row = again.job(result["job_id"])
    assert job_row["state"] == "stopped"
    kept = again.picks(result["job_id"])
    assert sum(p.status == "picked" for p in kept) == moved  # every part in a bin is on record
    assert not again.pending_path.exists()


@pytest.mark.parametrize("moment", ["planning", "picking", "second-pick"])
def test_estop_at_any_moment_leaves_consistent_records_and_resume_finishes(
    cell, config, records, moment
):
    world = cell.world
    n = len(world.parts)
    events = Watch()
    job = make_job(cell, events, records)
    runner, result = start(job)
    budget = job_budget_s(cell.arm, config, 1)
    if moment == "planning":
        assert events.entered[JobState.PLANNING].wait(budget)
    elif moment == "picking":
        assert events.picking.wait(budget)
    else:
        assert events.picked.wait(budget)
        assert events.picking.wait(budget)
    job.estop()
    cell.arm.emergency_stop()
    runner.join(pick_seconds(cell.arm, config) + 10)
    assert not runner.is_alive()
    assert result["state"] == "stopped" and result["reason"] == "emergency stop"
    job_id = result["job_id"]
    rows = statuses(config.job.records, job_id)
    assert "picking" not in rows and rows.count("interrupted") <= 1
    assert set(rows) <= {"picked", "interrupted", "aborted"}
    in_bins = sum(world.bin_counts.values())
    assert rows.count("picked") <= in_bins <= rows.count("picked") + rows.count("interrupted")
    assert parts_accounted(world) == n
    assert records.job(job_id)["state"] == "stopped"
    # the operator clears the e-stop and resumes: a part in the jaws goes back where it lay
    world.load_state(world.to_state())
    summary = resumed_job(cell, records, job_id).run()
    assert summary["state"] == "done" and world.parts == ()
    assert sum(world.bin_counts.values()) == n
    final = statuses(config.job.records, job_id)
    assert set(final) <= set(FINAL_STATUSES) and final.count("done") == n


def test_a_detector_error_faults_the_job_and_keeps_what_was_done(cell, config, records):
    calls = []

    def detect(image):
        calls.append(1)
        if len(calls) == 2:  # the verification after the first round
            raise RuntimeError("model exploded")
        return cell.detector.detect(image)

    n = len(cell.world.parts)
    summary = make_job(cell, Watch(), records, detect=detect).run()
    assert summary["state"] == "faulted" and "RuntimeError: model exploded" in summary["reason"]
    job_id = summary["job_id"]
    assert records.job(job_id)["state"] == "faulted"
    assert records.job(job_id)["reason"] == summary["reason"]
    assert statuses(config.job.records, job_id) == ["picked"] * n  # moved, not yet verified
    summary = resumed_job(cell, records, job_id).run()  # the verification, done by a resume
    assert summary["state"] == "done" and summary["settled"] == {"done": n}
    assert statuses(config.job.records, job_id) == ["done"] * n


def test_a_planner_error_faults_the_job_before_anything_moves(cell, config, records):
    def plan(problem, on_generation, should_stop):
        raise ValueError("planner: no feasible order")

    summary = make_job(cell, Watch(), records, plan=plan).run()
    assert summary["state"] == "faulted" and "no feasible order" in summary["reason"]
    assert statuses(config.job.records, summary["job_id"]) == []
    assert records.job(summary["job_id"])["state"] == "faulted"
    assert sum(cell.world.bin_counts.values()) == 0


def test_a_camera_unplugged_mid_job_pauses_it_and_the_job_continues(cell, config, records):
    camera = UnpluggableCamera(cell.camera)
    events = Watch()
    job = make_job(cell, events, records, capture=direct_capture(camera, timeout_s=0.5))
    n = len(cell.world.parts)
    runner, result = start(job)
    assert events.picked.wait(job_budget_s(cell.arm, config, 1))
    camera.unplug(n * pick_seconds(cell.arm, config) + 1.5)  # gone until after the round
    assert events.camera_paused.wait(job_budget_s(cell.arm, config, n))
    assert "unplugged" in job.reason
    runner.join(job_budget_s(cell.arm, config, n))
    assert not runner.is_alive()
    assert result["state"] == "done" and result["reason"] == "table clear"
    assert cell.world.parts == () and result["job_picks"] == {"done": n}
    states = [s for s, _ in events.states]
    paused_at = states.index(JobState.PAUSED)
    assert states[paused_at + 1] == JobState.CAPTURING  # back to where it was
    kinds = Counter(e["kind"] for e in records.events(result["job_id"]))
    assert kinds["paused"] >= 1 and kinds["running"] >= 1


def test_a_resume_picks_every_part_left_and_none_twice(cell, config, records):
    """A job stopped half way, resumed: the parts in the bins stay there, the rest are picked."""
    world = cell.world
    n = len(world.parts)
    events = Watch()
    job = make_job(cell, events, records)
    runner, result = start(job)
    for _ in range(2):
        assert events.picked.wait(job_budget_s(cell.arm, config, 1))
        events.picked.clear()
    job.stop()
    runner.join(pick_seconds(cell.arm, config) + 10)
    assert result["state"] == "stopped"
    moved = sum(world.bin_counts.values())
    assert 2 <= moved < n
    summary = resumed_job(cell, records, result["job_id"]).run()
    assert summary["session"] == 1 and summary["settled"] == {"done": moved}
    assert summary["parts_found"] == n - moved
    assert world.parts == () and sum(world.bin_counts.values()) == n
    picks = records.picks(result["job_id"])
    done = [p for p in picks if p.status == "done"]
    assert len(done) == n
    # each done row is a different part (none picked twice)
    pairs = [(a, b) for i, a in enumerate(done) for b in done[i + 1 :]]
    assert all(math.dist((a.x_mm, a.y_mm), (b.x_mm, b.y_mm)) > 5.0 for a, b in pairs)
