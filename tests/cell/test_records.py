from __future__ import annotations

import sqlite3
import subprocess
import sys
import threading

import pytest
from support import records_locked

from sorter_gui.cell.history import job_data, jobs_data
from sorter_gui.cell.record_types import PickRecord, RecordOp
from sorter_gui.cell.records import JobRecords, RecordsError
from sorter_gui.cell.records_owner import owner_of_this_process
from sorter_gui.cell.records_schema import APPLICATION_ID, SCHEMA_VERSION
from sorter_gui.cell.records_writer import RecordsWriter


def _pick(job_id: int, seq: int, status: str = "done") -> PickRecord:
    return PickRecord(
        job_id, 0, seq, f"p{seq}", "drcode", 1, 200.0 + seq, -3.5, 45.0, status, None, 0.8
    )


def test_jobs_and_picks_survive_reopening(tmp_path):
    path = tmp_path / "sub" / "jobs.sqlite"
    records = JobRecords(path)
    job = records.start_job({"planner": {"method": "best"}})
    records.add_pick(_pick(job, 1))
    records.add_pick(_pick(job, 2, "missed"))
    records.finish_job(job, "done", {"parts_left": 0})
    records.close()

    again = JobRecords(path)
    assert again.job_ids() == [job]
    row = again.job(job)
    assert row["state"] == "done"
    assert row["summary"] == {"parts_left": 0}
    assert row["config"]["planner"]["method"] == "best"
    assert row["finished_at"] >= row["started_at"]
    assert [p.status for p in again.picks(job)] == ["done", "missed"]
    assert again.picks(job)[0] == _pick(job, 1)
    # a plain sqlite3 client sees the same rows: it is a real database file
    with sqlite3.connect(path) as conn:
        assert conn.execute("SELECT COUNT(*) FROM picks").fetchone()[0] == 2


def test_writes_from_another_thread(tmp_path):
    records = JobRecords(tmp_path / "jobs.sqlite")
    job = records.start_job({})
    errors: list[BaseException] = []

    def worker() -> None:
        try:
            for seq in range(5):
                records.add_pick(_pick(job, seq))
            records.close()
        except BaseException as exc:  # reported below
            errors.append(exc)

    t = threading.Thread(target=worker)
    t.start()
    t.join(10)
    assert not errors
    assert len(records.picks(job)) == 5


def test_unknown_job_and_unusable_path(tmp_path):
    records = JobRecords(tmp_path / "jobs.sqlite")
    with pytest.raises(KeyError, match="no job 42"):
        records.job(42)
    (tmp_path / "dir.sqlite").mkdir()
    with pytest.raises(OSError, match="is a folder"):
        JobRecords(tmp_path / "dir.sqlite")


# --- schema 2: versioned, migrated, checked on open -------------------------------------

LEGACY_SCHEMA = """
CREATE TABLE jobs (
    id INTEGER PRIMARY KEY AUTOINCREMENT, started_at REAL NOT NULL, finished_at REAL,
    state TEXT NOT NULL, config TEXT NOT NULL, summary TEXT
);
CREATE TABLE picks (
    id INTEGER PRIMARY KEY AUTOINCREMENT, job_id INTEGER NOT NULL REFERENCES jobs(id),
    round INTEGER NOT NULL, seq INTEGER NOT NULL, part TEXT NOT NULL, category TEXT NOT NULL,
    direction INTEGER NOT NULL, x_mm REAL NOT NULL, y_mm REAL NOT NULL, r_deg REAL NOT NULL,
    status TEXT NOT NULL, error TEXT, seconds REAL NOT NULL, recorded_at REAL NOT NULL
);
CREATE INDEX picks_job ON picks(job_id);
"""


def _legacy_file(path):
    """A records file as the code before schema versioning wrote it, one job left running."""
    with sqlite3.connect(path) as conn:
        conn.executescript(LEGACY_SCHEMA)
        conn.execute("INSERT INTO jobs VALUES (1, 10.0, 20.0, 'done', '{}', '{\"parts_left\": 0}')")
        conn.execute("INSERT INTO jobs VALUES (2, 30.0, NULL, 'running', '{}', NULL)")
        for seq in (1, 2):
            conn.execute(
                "INSERT INTO picks (job_id, round, seq, part, category, direction, x_mm, y_mm,"
                " r_deg, status, error, seconds, recorded_at)"
                " VALUES (1, 0, ?, 'p', 'drcode', 1, 200, 0, 45, 'done', NULL, 0.8, 15.0)",
                (seq,),
            )
    return path


def test_a_new_file_is_schema_2_in_wal_mode(tmp_path):
    records = JobRecords(tmp_path / "jobs.sqlite")
    records.close()
    with sqlite3.connect(tmp_path / "jobs.sqlite") as conn:
        assert conn.execute("PRAGMA user_version").fetchone()[0] == SCHEMA_VERSION == 2
        assert conn.execute("PRAGMA application_id").fetchone()[0] == APPLICATION_ID
        assert conn.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
        tables = {r[0] for r in conn.execute("SELECT name FROM sqlite_master WHERE type='table'")}
    assert {"jobs", "picks", "rounds", "events"} <= tables


def test_a_schema_1_file_is_migrated_keeping_its_rows(tmp_path):
    path = _legacy_file(tmp_path / "old.sqlite")
    records = JobRecords(path)
    assert records.job_ids() == [1, 2]
    assert records.job(1)["summary"] == {"parts_left": 0}
    picks = records.picks(1)
    assert [(p.seq, p.status, p.session) for p in picks] == [(1, "done", 0), (2, "done", 0)]
    # the job the old code left running forever is marked at the next start
    marked = records.mark_interrupted()
    assert [m["id"] for m in marked] == [2]
    assert records.job(2)["state"] == "interrupted"
    # and the migrated file takes new rows
    records.upsert_pick(_pick(1, 3))
    assert len(records.picks(1)) == 3
    with sqlite3.connect(path) as conn:
        assert conn.execute("PRAGMA user_version").fetchone()[0] == SCHEMA_VERSION


@pytest.mark.parametrize(
    "make, expected",
    [
        (lambda p: p.write_bytes(b"\x00garbage" * 500), "not a usable SQLite database"),
        (lambda p: p.write_text("job,state\n1,done\n"), "not a usable SQLite database"),
        (
            lambda p: sqlite3.connect(p).executescript("CREATE TABLE invoices (n INTEGER);"),
            "another program's SQLite database (tables invoices)",
        ),
        (
            lambda p: sqlite3.connect(p).executescript(
                "PRAGMA application_id = 1234; CREATE TABLE jobs (x); CREATE TABLE picks (y);"
            ),
            "another program's SQLite database (application id 0x4d2)",
        ),
        (
            lambda p: sqlite3.connect(p).executescript(
                "CREATE TABLE jobs (id INTEGER); CREATE TABLE picks (id INTEGER);"
            ),
            "table jobs lacks columns",
        ),
        (
            lambda p: sqlite3.connect(p).executescript(LEGACY_SCHEMA + "PRAGMA user_version = 7;"),
            "written by a newer sorter_gui (records schema 7)",
        ),
    ],
    ids=["binary", "text", "foreign", "foreign-app", "wrong-columns", "newer"],
)
def test_files_that_are_not_our_records_are_refused_in_one_line(tmp_path, make, expected):
    path = tmp_path / "jobs.sqlite"
    make(path)
    before = path.read_bytes()
    with pytest.raises(RecordsError) as info:
        JobRecords(path)
    message = str(info.value)
    assert str(path) in message and expected in message and "\n" not in message
    assert path.read_bytes() == before  # never touched


def test_a_damaged_database_is_refused(tmp_path):
    path = tmp_path / "jobs.sqlite"
    records = JobRecords(path)
    job = records.start_job({})
    for seq in range(200):
        records.upsert_pick(_pick(job, seq))
    records.close()
    with sqlite3.connect(path) as conn:
        conn.execute("PRAGMA wal_checkpoint(TRUNCATE)")
    data = bytearray(path.read_bytes())
    page = 4096
    data[2 * page : 4 * page] = b"\xff" * (2 * page)  # two pages of the picks table destroyed
    path.write_bytes(bytes(data))
    with pytest.raises(RecordsError, match=r"jobs\.sqlite: .*(damaged|malformed|not a usable)"):
        JobRecords(path)


def test_a_locked_file_is_refused_in_one_line_naming_it(tmp_path):
    path = tmp_path / "jobs.sqlite"
    JobRecords(path).close()
    with records_locked(path), pytest.raises(RecordsError) as info:
        JobRecords(path, busy_timeout_s=0.2)
    assert str(path) in str(info.value) and "locked by another program" in str(info.value)
    JobRecords(path).close()  # fine once the other program lets go


def test_a_viewer_holding_a_read_transaction_never_blocks_the_writes(tmp_path):
    path = tmp_path / "jobs.sqlite"
    # no busy timeout at all: a write that had to wait for the viewer would fail at once
    records = JobRecords(path, busy_timeout_s=0.0)
    job = records.start_job({})
    viewer = sqlite3.connect(path, isolation_level=None)
    viewer.execute("BEGIN")
    assert viewer.execute("SELECT COUNT(*) FROM picks").fetchone()[0] == 0
    for seq in range(20):
        records.upsert_pick(_pick(job, seq))
    records.finish_job(job, "done", {})
    assert viewer.execute("SELECT COUNT(*) FROM picks").fetchone()[0] == 0  # its snapshot
    viewer.execute("COMMIT")
    assert viewer.execute("SELECT COUNT(*) FROM picks").fetchone()[0] == 20
    viewer.close()


def test_a_pick_row_is_updated_in_place_as_the_attempt_goes(tmp_path):
    records = JobRecords(tmp_path / "jobs.sqlite")
    job = records.start_job({})
    for status in ("picking", "picked", "done"):
        records.upsert_pick(_pick(job, 1, status))
    assert [p.status for p in records.picks(job)] == ["done"]
    records.upsert_pick(PickRecord(**{**_pick(job, 1).__dict__, "session": 1, "status": "done"}))
    assert [(p.session, p.status) for p in records.picks(job)] == [(0, "done"), (1, "done")]


def _dead_pid() -> int:
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


def test_jobs_of_dead_processes_are_interrupted_and_live_ones_left_alone(tmp_path):
    records = JobRecords(tmp_path / "jobs.sqlite")
    dead = dict(owner_of_this_process(), pid=_dead_pid(), program="sorter-job")
    killed = records.start_job({}, owner=dead)
    records.upsert_pick(_pick(killed, 1, "done"))
    records.upsert_pick(_pick(killed, 2, "picking"))
    mine = records.start_job({})  # owned by this (live) process
    marked = records.mark_interrupted()
    assert [m["id"] for m in marked] == [killed]
    assert "sorter-job (pid" in marked[0]["reason"] and "killed or crashed" in marked[0]["reason"]
    assert records.job(killed)["state"] == "interrupted"
    assert [p.status for p in records.picks(killed)] == ["done", "interrupted"]
    assert records.job(mine)["state"] == "running"
    with pytest.raises(RecordsError, match="still running"):
        records.resume_job(mine)
    assert records.resume_job(killed) == 1
    records.finish_job(killed, "stopped", {"reason": "stopped by operator"})
    assert records.resume_job(killed) == 2  # a stopped job can be resumed too
    assert records.job(killed)["sessions"] == 3
    records.finish_job(killed, "done", {"reason": "table clear"})
    with pytest.raises(RecordsError, match="done; nothing to resume"):
        records.resume_job(killed)
    kinds = [e["kind"] for e in records.events(killed)]
    assert kinds[0] == "started" and "interrupted" in kinds and kinds.count("resumed") == 2


def test_writes_the_database_refused_are_kept_in_a_journal_and_written_at_the_next_open(
    tmp_path,
):
    path = tmp_path / "jobs.sqlite"
    records = JobRecords(path, busy_timeout_s=0.1)
    job = records.start_job({})
    writer = RecordsWriter(records)
    assert writer.put(RecordOp("pick", {"record": _pick(job, 1)}))
    with records_locked(path):
        assert not writer.put(RecordOp("pick", {"record": _pick(job, 2)}))
        assert not writer.put(
            RecordOp("finish", {"job_id": job, "state": "stopped", "summary": {}})
        )
        assert writer.pending == 2 and "locked" in (writer.problem or "")
        journal = records.pending_path.read_text().splitlines()
        assert len(journal) == 2  # each kept write is on disk at once, not only in memory
    writer.close()  # this process ends here, say, without writing them
    again = JobRecords(path)  # the next start writes them
    assert [p.seq for p in again.picks(job)] == [1, 2]
    assert again.job(job)["state"] == "stopped"
    assert not again.pending_path.exists()


def test_kept_writes_go_in_order_once_the_database_is_back(tmp_path):
    path = tmp_path / "jobs.sqlite"
    records = JobRecords(path, busy_timeout_s=0.1)
    job = records.start_job({})
    writer = RecordsWriter(records)
    with records_locked(path):
        for status in ("picking", "picked", "done"):
            writer.put(RecordOp("pick", {"record": _pick(job, 1, status)}))
        assert writer.flush() is not None
    assert writer.flush() is None and writer.pending == 0
    assert [p.status for p in records.picks(job)] == ["done"]
    assert not records.pending_path.exists()


def test_a_record_op_survives_its_json_form():
    op = RecordOp("pick", {"record": PickRecord(**{**_pick(3, 1).__dict__, "box": (1, 2, 3, 4)})})
    back = RecordOp.from_json(op.to_json())
    assert back == op


def test_history_reads_a_file_read_only(tmp_path):
    path = tmp_path / "jobs.sqlite"
    records = JobRecords(path)
    job = records.start_job({})
    records.upsert_pick(_pick(job, 1))
    reader = JobRecords(path, writable=False)
    assert [p.seq for p in reader.picks(job)] == [1]
    with pytest.raises(RecordsError, match="not found"):
        JobRecords(tmp_path / "none.sqlite", writable=False)
    legacy = _legacy_file(tmp_path / "old.sqlite")
    with pytest.raises(RecordsError, match="schema 1; open it once"):
        JobRecords(legacy, writable=False)


def test_history_shows_a_job_of_a_dead_process_as_interrupted_before_it_is_marked(tmp_path):
    path = tmp_path / "jobs.sqlite"
    records = JobRecords(path)
    dead = dict(owner_of_this_process(), pid=_dead_pid(), program="sorter-job")
    killed = records.start_job({}, owner=dead)
    mine = records.start_job({})
    reader = JobRecords(path, writable=False)
    states = {j["id"]: (j["state"], j["reason"]) for j in jobs_data(reader)}
    assert states[mine] == ("running", None)
    assert states[killed][0] == "interrupted" and "sorter-job (pid" in states[killed][1]
    assert job_data(reader, killed)["job"]["state"] == "interrupted"
    assert records.job(killed)["state"] == "running"  # the file itself is left as it is
