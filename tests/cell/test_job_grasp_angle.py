"""Parts at any angle through the whole job: the class angle misses them, the continuous angle
clears the table, and an uncertain angle is looked at again rather than grasped blind.

The detector here reads the simulated camera's ground truth (exact boxes and angles), so what
is tested is the job, the calibration and the gripper, not a model."""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import replace

import numpy as np
import pytest

from sorter_gui.cell.job import JobState, SortJob
from sorter_gui.cell.job_cli import DirectArm, direct_capture
from sorter_gui.cell.planner_service import plan_function
from sorter_gui.vision.detection import Detection, Detector


class TruthDetector(Detector):
    """The parts the simulated camera sees, as ``detection(label, call)`` makes them."""

    def __init__(self, camera, detection: Callable) -> None:  # type: ignore[no-untyped-def]
        self.camera = camera
        self.detection = detection
        self.calls = 0

    def detect(self, image: np.ndarray) -> list[Detection]:
        self.calls += 1
        out = []
        for lab in self.camera.annotations():
            x, y, w, h = lab.bbox_xywh
            out.append(self.detection(lab, (x, y, x + w, y + h), self.calls))
        return out


def continuous(lab, box, call):  # type: ignore[no-untyped-def]
    return Detection(box, lab.category, lab.direction, 0.9, angle_deg=lab.angle_deg)


def class_angle(lab, box, call):  # type: ignore[no-untyped-def]
    return Detection(box, lab.category, lab.direction, 0.9)  # no angle: the class's nominal


class States:
    def __init__(self) -> None:
        self.reasons: list[tuple[JobState, str]] = []
        self.lock = threading.Lock()

    def state_changed(self, state, reason):  # type: ignore[no-untyped-def]
        with self.lock:
            self.reasons.append((state, reason))


def run_job(parts, detection, **settings) -> tuple[dict, TruthDetector, States]:  # type: ignore[no-untyped-def]
    detector = TruthDetector(parts.camera, detection)
    events = States()
    parts.camera.open()
    parts.arm.connect()
    try:
        job = SortJob(
            replace(parts.job_settings(), **settings),
            capture=direct_capture(parts.camera),
            detect=detector.detect,
            plan_fn=plan_function(parts.config.planner),
            arm=DirectArm(parts.arm),
            listener=events,
        )
        summary = job.run()
    finally:
        parts.arm.close()
        parts.camera.close()
    return summary, detector, events


@pytest.fixture
def table() -> str:
    """The kind table: no jaws taking room and no heaps, so a miss is the grasp angle's."""
    return "apart"


@pytest.fixture
def any_angle(config):  # type: ignore[no-untyped-def]
    from sorter_gui.cell.backends import build_cell

    cfg = config.model_copy(
        update={
            "sim": config.sim.model_copy(update={"parts": 8, "seed": 3, "angles": "any"}),
            "job": config.job.model_copy(update={"max_retries": 0}),
        }
    )
    return build_cell(cfg)


def test_the_class_angle_leaves_any_angle_parts_on_the_table(any_angle) -> None:
    summary, _, _ = run_job(any_angle, class_angle, min_angle_confidence=0.0)
    assert any_angle.world.misses >= 1 and len(any_angle.world.parts) >= 1, summary


def test_the_continuous_angle_clears_an_any_angle_table_at_the_first_attempt(any_angle) -> None:
    summary, _, _ = run_job(any_angle, continuous)
    assert summary["state"] == "done" and summary["reason"] == "table clear", summary
    assert any_angle.world.parts == () and any_angle.world.misses == 0


def test_an_uncertain_angle_is_looked_at_again_before_the_grasp(any_angle) -> None:
    """Every part's angle is unsure on the first look and sure on the next one."""

    def unsure_at_first(lab, box, call):  # type: ignore[no-untyped-def]
        confidence = 0.1 if call == 1 else 0.95
        return Detection(
            box, lab.category, lab.direction, 0.9, angle_deg=lab.angle_deg,
            angle_confidence=confidence,
        )  # fmt: skip

    summary, detector, events = run_job(any_angle, unsure_at_first)
    assert summary["reason"] == "table clear" and any_angle.world.misses == 0
    relooks = [r for s, r in events.reasons if s is JobState.DETECTING and "uncertain" in r]
    assert len(relooks) == 8  # one per part
    assert detector.calls == 1 + 8 + 1  # the first look, one more per part, the verification


def test_a_part_that_stays_uncertain_waits_for_the_next_round(config) -> None:
    from sorter_gui.cell.backends import build_cell

    cfg = config.model_copy(
        update={
            "sim": config.sim.model_copy(update={"parts": 3, "seed": 5, "angles": "any"}),
            "job": config.job.model_copy(update={"max_retries": 1}),
        }
    )
    parts = build_cell(cfg)

    def never_sure(lab, box, call):  # type: ignore[no-untyped-def]
        return Detection(
            box, lab.category, lab.direction, 0.9, angle_deg=lab.angle_deg, angle_confidence=0.2
        )

    summary, _, events = run_job(parts, never_sure, relooks=1)
    # round 0 grasps nothing (each part looked at twice), the last round grasps at the best
    # angle seen: here the true one
    assert summary["reason"] == "table clear" and parts.world.misses == 0, summary
    assert summary["picks"]["retried"] == 3 and summary["picks"]["done"] == 3
    relooks = [r for s, r in events.reasons if s is JobState.DETECTING and "uncertain" in r]
    assert len(relooks) == 3 + 3  # one more look per part in each round
