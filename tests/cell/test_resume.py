"""Settling the attempts a killed job left open against what the camera sees at the resume."""

from __future__ import annotations

from sorter_gui.cell.record_types import PickRecord
from sorter_gui.cell.resume import pending_attempts, settle_pending
from sorter_gui.cell.tasks import PickTask
from sorter_gui.domain.catalogue import PAPER_PARTS
from sorter_gui.vision.detection import Detection


def _attempt(seq: int, x: float, y: float, status: str, category: str = "drcode") -> PickRecord:
    return PickRecord(1, 0, seq, f"r0p{seq}", category, 1, x, y, 0.0, status, None, 0.0)


def _part(x: float, y: float, category: str = "drcode") -> PickTask:
    c = PAPER_PARTS.index(category)
    det = Detection((0.0, 0.0, 1.0, 1.0), c, 1, 0.9)
    drop = (150.0, 160.0, -20.0)
    return PickTask("r0p1", (x, y, -50.0), 0.0, drop, c, 1, 0.9, (0.0, 0.0), det, category)


def test_a_part_gone_from_the_table_was_picked_one_still_there_was_not():
    pending = [_attempt(1, 200, 0, "picking"), _attempt(2, 250, 40, "picked")]
    now = [_part(250.6, 40.3)]  # the second part is still there (detection noise)
    assert [s for _, s in settle_pending(pending, now, 6.0)] == ["done", "missed"]
    pending = [_attempt(1, 200, 0, "interrupted")]
    assert [s for _, s in settle_pending(pending, [_part(200.4, -0.2)], 6.0)] == ["aborted"]


def test_one_part_explains_one_attempt_only_the_nearest():
    # two attempts at neighbouring parts; one part is left: only the attempt aimed at it failed
    pending = [_attempt(1, 200, 0, "picking"), _attempt(2, 204, 0, "picking")]
    settled = settle_pending(pending, [_part(203.5, 0)], 6.0)
    assert [(r.seq, s) for r, s in settled] == [(1, "done"), (2, "aborted")]


def test_another_category_or_farther_than_the_radius_is_not_the_same_part():
    pending = [_attempt(1, 200, 0, "picking", "drcode")]
    assert settle_pending(pending, [_part(200, 0, "inductance")], 6.0)[0][1] == "done"
    assert settle_pending(pending, [_part(207, 0)], 6.0)[0][1] == "done"


def test_only_open_attempts_are_settled():
    picks = [_attempt(i, 0, 0, s) for i, s in enumerate(["done", "picking", "aborted", "picked"])]
    assert [p.status for p in pending_attempts(picks)] == ["picking", "picked"]
