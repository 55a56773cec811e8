"""The job, pick and record states: written exactly as the bare strings they replaced, so old
records and JSON summaries read the same."""

from __future__ import annotations

import json
import sqlite3

from sorter_gui.domain.states import (
    FINAL_STATUSES,
    PENDING_STATUSES,
    RESUMABLE_STATES,
    JobState,
    PickStatus,
    RecordedState,
)


def test_states_are_written_as_their_strings() -> None:
    assert json.dumps({PickStatus.DONE: JobState.STOPPED}) == '{"done": "stopped"}'
    assert f"{RecordedState.INTERRUPTED}" == "interrupted" == str(RecordedState.INTERRUPTED)
    conn = sqlite3.connect(":memory:")
    conn.execute("CREATE TABLE t (s)")
    conn.execute("INSERT INTO t VALUES (?)", (PickStatus.MISSED,))
    assert conn.execute("SELECT s, typeof(s) FROM t").fetchall() == [("missed", "text")]


def test_a_pick_is_pending_or_final_never_both() -> None:
    assert set(PENDING_STATUSES) | set(FINAL_STATUSES) == set(PickStatus)
    assert not set(PENDING_STATUSES) & set(FINAL_STATUSES)
    assert all(PickStatus(s).pending for s in ("picking", "picked", "interrupted"))
    assert {s for s in PickStatus if s.unsuccessful} == {PickStatus.FAILED, PickStatus.MISSED}


def test_only_ended_jobs_are_finished_or_resumable() -> None:
    finished = {s for s in JobState if s.finished}
    assert finished == {
        JobState.DONE,
        JobState.STOPPED,
        JobState.FAULTED,
        JobState.INTERRUPTED,
        JobState.NEEDS_OPERATOR,
    }
    assert set(RESUMABLE_STATES) == set(RecordedState) - {
        RecordedState.RUNNING,
        RecordedState.PAUSED,
        RecordedState.DONE,
        RecordedState.NEEDS_OPERATOR,
    }
