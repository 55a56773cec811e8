"""The sorting job on the real simulated cell, run directly (no Qt threads)."""

from __future__ import annotations

import math
import threading
from dataclasses import replace

import pytest
from support import unlisted_parts

from sorter_gui.cell.job import JobState, PickOutcome, PlannedRound, SortJob
from sorter_gui.cell.job_cli import DirectArm, direct_capture
from sorter_gui.cell.planner_service import plan_function
from sorter_gui.cell.records import JobRecords
from sorter_gui.domain.arm import PickParams, Pose
from sorter_gui.sim.cell_config import job_budget_s, pick_seconds


class Recorder:
    def __init__(self) -> None:
        self.states: list[JobState] = []
        self.picks: list[PickOutcome] = []
        self.generations = 0
        self.plans: list[PlannedRound] = []
        self.counts = None
        self.first_pick = threading.Event()
        self.paused = threading.Event()

    def state_changed(self, state, reason):
        self.states.append(state)
        if state == JobState.PAUSED:
            self.paused.set()

    def generation(self, round, stats):
        self.generations += 1

    def planned(self, plan):
        self.plans.append(plan)

    def counts_changed(self, counts):
        self.counts = counts

    def pick_changed(self, outcome):
        self.picks.append(outcome)
        if outcome.status == "picking":
            self.first_pick.set()


def make_job(parts, events, arm=None, records=None):
    return SortJob(
        parts.job_settings(),
        capture=direct_capture(parts.camera),
        detect=parts.detector.detect,
        plan_fn=plan_function(parts.config.planner),
        arm=arm or DirectArm(parts.arm),
        listener=events,
        records=records,
    )


@pytest.fixture
def cell(parts):
    parts.camera.open()
    parts.arm.connect()
    yield parts
    parts.arm.close()
    parts.camera.close()


def test_a_job_on_the_hostile_table_sorts_or_lists_each_part_left(cell, config):
    """The simulated cell's default table (touching parts, heaps, strangers, drifting light,
    jaws that take room): the job ends done or ``needs operator``, with every catalogue part the
    sim still has on the table listed among the parts left or the obstacles, where it lies.
    Strangers binned, wrong bins and grasps at covered parts are the hostile benchmark's figures
    (``benchmarks/hostile.py``), not yet guarantees: a detector may take a stranger for a part."""
    world = cell.world
    assert config.sim.table == "hostile" and world.jaws is not None and world.lies_on()
    assert sum(world.is_stranger(p) for p in world.parts) == 3
    records = JobRecords(config.job.records)
    summary = make_job(cell, Recorder(), records=records).run()
    truth = world.sim_truth()
    assert summary["state"] in ("done", "needs operator"), summary
    assert truth["sorted"] > 0, truth
    assert unlisted_parts(world, summary) == [], (summary.get("left"), summary["obstacles"])
    if summary["state"] == "done":
        assert truth["sorted"] == truth["catalogue_parts"]
    assert records.job(summary["job_id"])["state"] == summary["state"]
    done = [p for p in records.picks(summary["job_id"]) if p.status == "done"]
    assert len(done) == summary["picks"]["done"]


@pytest.mark.parametrize("table", ["apart"])  # the kind table: every part done at the first go
def test_job_empties_the_table_and_records_it(cell, config):
    n = len(cell.world.parts)
    assert n == config.sim.parts
    records = JobRecords(config.job.records)
    events = Recorder()
    summary = make_job(cell, events, records=records).run()
    assert cell.world.parts == ()
    assert summary["state"] == "done" and summary["reason"] == "table clear"
    # the detector may see a part twice (then the second pick finds the place already clear)
    found = summary["parts_found"]
    assert found >= n and summary["parts_left"] == 0
    assert summary["picks"] == {"done": found, "failed": 0, "retried": 0}
    # the counts the panels were shown are the summary's
    c = events.counts
    assert (c.found, c.done, c.failed, c.retried) == (found, found, 0, 0)
    assert c.planned == c.made == found and c.left == 0
    assert sum(c["found"] for c in summary["per_category"].values()) == found
    assert sum(sum(c["by_direction"].values()) for c in summary["per_category"].values()) == found
    assert 0 < summary["path_mm"]["planned"] <= summary["path_mm"]["detection_order"] + 1e-6
    assert set(summary["phase_seconds"]) == {
        "capturing",
        "detecting",
        "planning",
        "picking",
        "verifying",
    }
    assert events.generations > 0
    assert events.states[0] == JobState.CAPTURING and events.states[-1] == JobState.DONE
    # the plan event carries the round whole: problem, tasks in detection order, result
    (plan,) = events.plans
    assert plan.round == 0 and len(plan.tasks) == found
    assert [item.id for item in plan.problem.items] == [t.id for t in plan.tasks]
    assert [t.id for t in plan.ordered] == list(plan.result.order_ids(plan.problem))
    assert summary["path_mm"] == {
        "planned": round(plan.length_mm, 1),
        "detection_order": round(plan.detection_order_mm, 1),
    }
    assert 0 < plan.lower_bound_mm <= plan.length_mm <= plan.detection_order_mm + 1e-6
    assert sum(cell.world.bin_counts.values()) == n
    assert [p.status for p in records.picks(summary["job_id"])] == ["done"] * found
    assert records.job(summary["job_id"])["state"] == "done"


class SkipFirst(DirectArm):
    """Leaves the first real part it is sent to where it is (as a slipped grasp would)."""

    def __init__(self, arm, world) -> None:
        super().__init__(arm)
        self.world = world
        self.skipped: str | None = None

    def pick_and_place(self, pick: Pose, drop: Pose, params: PickParams) -> None:
        if self.skipped is None:
            for part in self.world.parts:
                if math.dist(part.center, (pick.x, pick.y)) < 3.0:
                    self.skipped = part.id
                    return
        super().pick_and_place(pick, drop, params)


@pytest.mark.parametrize("table", ["apart"])  # the kind table: only the skipped part misses
def test_a_missed_part_is_retried(cell):
    arm = SkipFirst(cell.arm, cell.world)
    summary = make_job(cell, Recorder(), arm=arm).run()
    assert arm.skipped is not None
    assert cell.world.parts == ()
    assert summary["parts_left"] == 0
    picks = summary["picks"]
    assert picks["failed"] == 1  # the skipped one, seen again by the verification
    assert picks["retried"] >= 1 and picks["done"] == summary["parts_found"] - 1 + picks["retried"]
    assert summary["retry_rounds"] == 1


def test_pause_resume_and_stop(cell, config):
    events = Recorder()
    job = make_job(cell, events)
    job.pause()  # takes effect before the first pick
    result: dict = {}
    runner = threading.Thread(target=lambda: result.update(job.run()))
    runner.start()
    assert events.paused.wait(job_budget_s(cell.arm, config, 0))
    parts_before = len(cell.world.parts)
    # while paused nothing moves (waiting the time of two picks)
    assert not runner.join(2 * pick_seconds(cell.arm, config)) and runner.is_alive()
    assert len(cell.world.parts) == parts_before
    job.resume()
    assert events.first_pick.wait(10)
    job.stop()
    runner.join(job_budget_s(cell.arm, config, 2))
    assert not runner.is_alive()
    assert result["state"] == "stopped" and result["reason"] == "stopped by operator"
    assert 0 < len(cell.world.parts) < parts_before  # the current pick finished, no more


def test_estop_aborts_the_current_motion(cell, config):
    events = Recorder()
    job = make_job(cell, events)
    result: dict = {}
    runner = threading.Thread(target=lambda: result.update(job.run()))
    runner.start()
    assert events.first_pick.wait(job_budget_s(cell.arm, config, 0))
    job.estop()  # as JobService.estop does: mark the job, then the e-stop lane to the driver
    cell.arm.emergency_stop()
    runner.join(pick_seconds(cell.arm, config) + 5)
    assert not runner.is_alive()
    assert result["state"] == "stopped" and result["reason"] == "emergency stop"
    assert len(cell.world.parts) >= len(events.picks) - 1


def test_a_camera_that_stays_away_faults_the_job(cell):
    def broken(after_s):
        raise TimeoutError("no camera frame within 0.1 s")

    events = Recorder()
    job = SortJob(
        replace(cell.job_settings(), camera_wait_s=0.3, retry_interval_s=0.05),
        broken,
        cell.detector.detect,
        plan_function(cell.config.planner),
        DirectArm(cell.arm),
        events,
    )
    summary = job.run()
    assert summary["state"] == "faulted"
    assert "no camera frame" in summary["reason"]
    assert JobState.PAUSED in events.states  # it waited for the camera first


def test_parts_the_detector_misses_are_unseen_and_fail_the_job_on_the_simulated_cell(cell, capsys):
    from sorter_gui.cell.job_cli import table_clear

    blind = SortJob(
        cell.job_settings(),
        direct_capture(cell.camera),
        lambda image: [],
        plan_function(cell.config.planner),
        DirectArm(cell.arm),
    )
    summary = blind.run()
    # the detector saw nothing, but the frame's foreground says the table is not clear
    assert summary["state"] == "needs operator" and summary["parts_left"] == 0
    assert summary["left"] and {e["reason"] for e in summary["left"]} == {"unseen"}
    assert not table_clear(summary, cell.world)
    catalogue_parts = [p for p in cell.world.parts if not cell.world.is_stranger(p)]
    assert summary["sim_parts_on_table"] == len(catalogue_parts) > 0
    assert "still on the simulated table" in capsys.readouterr().err


def test_strangers_left_on_the_table_leave_it_clear(cell, capsys):
    from sorter_gui.cell.job_cli import table_clear

    world = cell.world
    strangers = [p for p in world.parts if world.is_stranger(p)]
    assert strangers  # the hostile table, the simulated cell's default
    removed = [world.remove_part(p.id) for p in world.parts if not world.is_stranger(p)]
    summary = {"state": "done", "parts_left": 0}
    assert table_clear(summary, world)
    assert summary["sim_parts_on_table"] == 0
    assert capsys.readouterr().err == ""
    world.add_part(removed[0])
    assert not table_clear(summary, world)
    assert summary["sim_parts_on_table"] == 1
