"""Job records in SQLite: jobs, pick attempts, the frames each round was planned from, events.

One connection per thread (sqlite3 connections must not cross threads). The file runs in WAL
journal mode (a viewer reading it never blocks the job's writes), with a busy timeout and
``synchronous = FULL``; every write is its own transaction (one per pick outcome), so a killed
process leaves every row written so far and no half rows. The schema and the checks made on
opening a file are in :mod:`sorter_gui.cell.records_schema`.
"""

from __future__ import annotations

import json
import logging
import os
import sqlite3
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager, suppress
from pathlib import Path
from typing import Any

from sorter_gui.cell.record_types import PICK_SQL_COLUMNS, PickRecord, RecordOp, RoundRecord
from sorter_gui.cell.records_owner import (
    owner_alive,
    owner_name,
    owner_of_this_process,
    seen_as_left,
)
from sorter_gui.cell.records_schema import (
    EXPECTED,
    RecordsError,
    RecordsUnavailable,
    check_and_migrate,
    unavailable,
)
from sorter_gui.domain.states import LIVE_STATES, PickStatus, RecordedState

log = logging.getLogger(__name__)

__all__ = ["JobRecords", "RecordsError", "RecordsUnavailable"]


# --- the database ----------------------------------------------------------------------


class JobRecords:
    """The job database at ``path`` (created with its folder on first use).

    ``writable=False`` opens an existing file read-only (history); the default checks that the
    file can be written, migrates an older schema and replays writes a previous process could
    not make (the ``.pending.jsonl`` journal beside it). Raises :class:`RecordsError`.
    """

    def __init__(
        self, path: str | Path, *, writable: bool = True, busy_timeout_s: float = 2.0
    ) -> None:
        self.path = Path(path)
        self.writable = writable
        self.busy_timeout_s = float(busy_timeout_s)
        self.pending_path = self.path.with_name(self.path.name + ".pending.jsonl")
        self._local = threading.local()
        self._open()  # fail early, in the constructing thread, on an unusable file
        if writable:
            self.replay_pending()

    # --- connections ------------------------------------------------------------------

    def _new_connection(self) -> sqlite3.Connection:
        if self.writable:
            conn = sqlite3.connect(self.path, timeout=self.busy_timeout_s, isolation_level=None)
            conn.execute("PRAGMA synchronous = FULL")
        else:
            uri = f"file:{self.path.resolve()}?mode=ro"
            conn = sqlite3.connect(uri, uri=True, timeout=self.busy_timeout_s, isolation_level=None)
        return conn

    def _connect(self) -> sqlite3.Connection:
        conn: sqlite3.Connection | None = getattr(self._local, "conn", None)
        if conn is None:
            try:
                conn = self._new_connection()
            except sqlite3.Error as exc:
                raise unavailable(self.path, exc) from None
            self._local.conn = conn
        return conn

    def close(self) -> None:
        """Close the calling thread's connection."""
        conn = getattr(self._local, "conn", None)
        if conn is not None:
            conn.close()
            self._local.conn = None

    @contextmanager
    def _write(self) -> Iterator[sqlite3.Connection]:
        """One write transaction (BEGIN IMMEDIATE takes the lock first, within the busy
        timeout); any sqlite error becomes :class:`RecordsUnavailable`."""
        conn = self._connect()
        try:
            conn.execute("BEGIN IMMEDIATE")
            try:
                yield conn
            except BaseException:
                conn.execute("ROLLBACK")
                raise
            conn.execute("COMMIT")
        except sqlite3.Error as exc:
            if conn.in_transaction:
                with suppress(sqlite3.Error):
                    conn.execute("ROLLBACK")
            raise unavailable(self.path, exc) from None

    def _read(self, sql: str, args: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
        try:
            return self._connect().execute(sql, args).fetchall()
        except sqlite3.Error as exc:
            raise unavailable(self.path, exc) from None

    # --- opening: the checks and the migration ------------------------------------------

    def _open(self) -> None:
        p = self.path
        if p.is_dir():
            raise RecordsError(f"{p}: is a folder; expected {EXPECTED}")
        if not self.writable and not p.is_file():
            raise RecordsError(f"{p}: job records not found; expected {EXPECTED}")
        try:
            p.parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise RecordsError(f"{p}: cannot create its folder ({exc.strerror or exc})") from None
        try:
            conn = self._new_connection()
            self._local.conn = conn
            check_and_migrate(conn, p, self.writable)
        except RecordsError:
            self.close()
            raise
        except sqlite3.OperationalError as exc:  # locked, or cannot be read
            self.close()
            raise RecordsError(str(unavailable(p, exc))) from None
        except sqlite3.DatabaseError as exc:
            self.close()
            raise RecordsError(
                f"{p}: not a usable SQLite database ({exc}): corrupt or another kind of file; "
                f"expected {EXPECTED}"
            ) from None

    # --- writes that a previous process could not make -----------------------------------

    def journal(self, ops: list[RecordOp]) -> bool:
        """Append ``ops`` to the journal beside the database (fsync'd); False if that fails too."""
        try:
            with open(self.pending_path, "a", encoding="utf-8") as handle:
                for op in ops:
                    handle.write(op.to_json() + "\n")
                handle.flush()
                os.fsync(handle.fileno())
        except OSError as exc:
            log.error("%s: cannot keep unwritten records there either: %s", self.pending_path, exc)
            return False
        return True

    def clear_journal(self) -> None:
        self.pending_path.unlink(missing_ok=True)

    def replay_pending(self) -> int:
        """Write what the journal holds (ops are idempotent), then remove it."""
        if not self.pending_path.is_file():
            return 0
        try:
            lines = self.pending_path.read_text(encoding="utf-8").splitlines()
        except OSError as exc:
            raise RecordsError(f"{self.pending_path}: cannot read kept records: {exc}") from None
        ops = []
        for number, line in enumerate(lines, start=1):
            if not line.strip():
                continue
            try:
                ops.append(RecordOp.from_json(line))
            except (ValueError, KeyError, TypeError) as exc:
                # the last line of a process killed while appending may be cut short
                log.warning("%s line %d skipped: %s", self.pending_path, number, exc)
        for op in ops:
            self.apply(op)
        self.clear_journal()
        if ops:
            log.info("%s: %d record write(s) kept from an earlier run written", self.path, len(ops))
        return len(ops)

    # --- writes -----------------------------------------------------------------------

    def apply(self, op: RecordOp) -> None:
        """Make one queued write (see :class:`RecordOp`)."""
        a = op.args
        if op.kind == "pick":
            self.upsert_pick(a["record"])
        elif op.kind == "state":
            self.set_job_state(a["job_id"], a["state"], a.get("reason"), a.get("at"))
        elif op.kind == "finish":
            self.finish_job(a["job_id"], a["state"], a["summary"], a.get("at"))
        elif op.kind == "event":
            self.add_event(a["job_id"], a["kind"], a["text"], a.get("at"))
        elif op.kind == "round":
            self.add_round(a["record"])
        else:
            raise ValueError(f"unknown records operation {op.kind!r}")

    def start_job(self, config: dict[str, Any], owner: dict[str, Any] | None = None) -> int:
        now = time.time()
        owner_json = json.dumps(owner or owner_of_this_process())
        with self._write() as conn:
            cur = conn.execute(
                "INSERT INTO jobs (started_at, state, config, owner, sessions, updated_at)"
                " VALUES (?, ?, ?, ?, 1, ?)",
                (now, RecordedState.RUNNING, json.dumps(config, default=str), owner_json, now),
            )
            job_id = int(cur.lastrowid or 0)
            conn.execute(
                "INSERT OR IGNORE INTO events (job_id, at, kind, text) VALUES (?, ?, ?, ?)",
                (job_id, now, "started", "job started"),
            )
        return job_id

    def resume_job(self, job_id: int, owner: dict[str, Any] | None = None) -> int:
        """Take over an unfinished job: returns the new session number (1 for the first
        resume). Raises ``KeyError`` for an unknown job, :class:`RecordsError` when it is not
        resumable (done, or still running in a live process)."""
        job = self.job(job_id)
        if job["state"] in LIVE_STATES and owner_alive(job["owner"]):
            who = job["owner"] or {}
            raise RecordsError(
                f"{self.path}: job {job_id} is still {job['state']} in {who.get('program')} "
                f"(pid {who.get('pid')})"
            )
        if job["state"] == RecordedState.DONE:
            raise RecordsError(f"{self.path}: job {job_id} is done; nothing to resume")
        now = time.time()
        with self._write() as conn:
            _interrupt_open_picks(conn, job_id)
            conn.execute(
                "UPDATE jobs SET state = ?, reason = NULL, finished_at = NULL, owner = ?,"
                " sessions = sessions + 1, updated_at = ? WHERE id = ?",
                (RecordedState.RUNNING, json.dumps(owner or owner_of_this_process()), now, job_id),
            )
            session = int(
                conn.execute("SELECT sessions FROM jobs WHERE id = ?", (job_id,)).fetchone()[0]
            )
            conn.execute(
                "INSERT OR IGNORE INTO events (job_id, at, kind, text) VALUES (?, ?, ?, ?)",
                (job_id, now, "resumed", f"resumed (session {session - 1})"),
            )
        return session - 1

    def upsert_pick(self, record: PickRecord) -> None:
        box = None if record.box is None else json.dumps([float(v) for v in record.box])
        values = (
            record.job_id,
            record.round,
            record.seq,
            record.part,
            record.category,
            record.direction,
            record.x_mm,
            record.y_mm,
            record.r_deg,
            record.status,
            record.error,
            record.seconds,
            record.session,
            record.angle_deg,
            record.score,
            box,
            time.time(),
        )
        with self._write() as conn:
            conn.execute(
                f"INSERT INTO picks ({PICK_SQL_COLUMNS}, recorded_at)"
                " VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)"
                " ON CONFLICT (job_id, session, round, seq) DO UPDATE SET status = excluded.status,"
                " error = excluded.error, seconds = excluded.seconds,"
                " recorded_at = excluded.recorded_at",
                values,
            )

    add_pick = upsert_pick

    def set_job_state(
        self, job_id: int, state: str, reason: str | None = None, at: float | None = None
    ) -> None:
        now = at or time.time()
        with self._write() as conn:
            conn.execute(
                "UPDATE jobs SET state = ?, reason = ?, updated_at = ? WHERE id = ?",
                (state, reason, now, job_id),
            )
            conn.execute(
                "INSERT OR IGNORE INTO events (job_id, at, kind, text) VALUES (?, ?, ?, ?)",
                (job_id, now, state, reason or state),
            )

    def finish_job(
        self, job_id: int, state: str, summary: dict[str, Any], at: float | None = None
    ) -> None:
        now = at or time.time()
        reason = summary.get("reason") or None
        with self._write() as conn:
            conn.execute(
                "UPDATE jobs SET finished_at = ?, state = ?, summary = ?, reason = ?,"
                " updated_at = ? WHERE id = ?",
                (now, state, json.dumps(summary, default=str), reason, now, job_id),
            )
            conn.execute(
                "INSERT OR IGNORE INTO events (job_id, at, kind, text) VALUES (?, ?, ?, ?)",
                (job_id, now, state, reason or state),
            )

    def add_event(self, job_id: int, kind: str, text: str, at: float | None = None) -> None:
        with self._write() as conn:
            conn.execute(
                "INSERT OR IGNORE INTO events (job_id, at, kind, text) VALUES (?, ?, ?, ?)",
                (job_id, at or time.time(), kind, text),
            )

    def add_round(self, record: RoundRecord) -> None:
        with self._write() as conn:
            conn.execute(
                "INSERT OR REPLACE INTO rounds (job_id, session, round, kind, captured_at,"
                " frame_id, width, height, image, detections)"
                " VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                (
                    record.job_id,
                    record.session,
                    record.round,
                    record.kind,
                    record.captured_at,
                    record.frame_id,
                    record.width,
                    record.height,
                    record.image,
                    json.dumps(record.detections),
                ),
            )

    def mark_interrupted(self) -> list[dict[str, Any]]:
        """Jobs left ``running`` / ``paused`` by a process that is gone (killed, crashed, power
        lost) become ``interrupted``; returns them (id, reason)."""
        marked = []
        for job_id, state, owner_json in self._read(
            "SELECT id, state, owner FROM jobs WHERE state IN (?, ?)", LIVE_STATES
        ):
            owner = json.loads(owner_json) if owner_json else None
            if owner_alive(owner):
                continue
            reason = f"{owner_name(owner)} ended while the job was {state} (killed or crashed)"
            now = time.time()
            with self._write() as conn:
                _interrupt_open_picks(conn, job_id)
                conn.execute(
                    "UPDATE jobs SET state = ?, reason = ?, updated_at = ? WHERE id = ?",
                    (RecordedState.INTERRUPTED, reason, now, job_id),
                )
                conn.execute(
                    "INSERT OR IGNORE INTO events (job_id, at, kind, text) VALUES (?, ?, ?, ?)",
                    (job_id, now, RecordedState.INTERRUPTED, reason),
                )
            log.warning("job %d was interrupted: %s", job_id, reason)
            marked.append({"id": job_id, "reason": reason})
        return marked

    # --- reads ------------------------------------------------------------------------

    def job(self, job_id: int) -> dict[str, Any]:
        rows = self._read(
            "SELECT id, started_at, finished_at, state, config, summary, reason, owner, sessions,"
            " updated_at FROM jobs WHERE id = ?",
            (job_id,),
        )
        if not rows:
            raise KeyError(f"no job {job_id} in {self.path}")
        return _job_dict(rows[0])

    def job_ids(self) -> list[int]:
        return [r[0] for r in self._read("SELECT id FROM jobs ORDER BY id")]

    def latest_job(self) -> dict[str, Any] | None:
        rows = self._read(
            "SELECT id, started_at, finished_at, state, config, summary, reason, owner, sessions,"
            " updated_at FROM jobs ORDER BY id DESC LIMIT 1"
        )
        return _job_dict(rows[0]) if rows else None

    def jobs(self, limit: int | None = None) -> list[dict[str, Any]]:
        """Jobs, newest first, with pick counts per status (no config, no summary)."""
        rows = self._read(
            "SELECT id, started_at, finished_at, state, reason, sessions, owner FROM jobs"
            " ORDER BY id DESC" + ("" if limit is None else f" LIMIT {int(limit)}")
        )
        counts: dict[int, dict[str, int]] = {}
        for job_id, status, n in self._read(
            "SELECT job_id, status, COUNT(*) FROM picks GROUP BY job_id, status"
        ):
            counts.setdefault(job_id, {})[status] = n
        return [
            seen_as_left(
                {
                    "id": r[0],
                    "started_at": r[1],
                    "finished_at": r[2],
                    "state": r[3],
                    "reason": r[4],
                    "sessions": r[5],
                    "picks": counts.get(r[0], {}),
                },
                json.loads(r[6]) if r[6] else None,
            )
            for r in rows
        ]

    def picks(self, job_id: int) -> list[PickRecord]:
        rows = self._read(
            f"SELECT {PICK_SQL_COLUMNS} FROM picks WHERE job_id = ? ORDER BY session, round, seq",
            (job_id,),
        )
        return [_pick_record(row) for row in rows]

    def rounds(self, job_id: int) -> list[RoundRecord]:
        """The job's frames with their detections (without the image: :meth:`round_image`)."""
        rows = self._read(
            "SELECT job_id, session, round, kind, captured_at, frame_id, width, height, detections"
            " FROM rounds WHERE job_id = ? ORDER BY session, round",
            (job_id,),
        )
        return [RoundRecord(*row[:8], detections=json.loads(row[8])) for row in rows]

    def round_image(self, job_id: int, session: int, round: int) -> bytes | None:
        rows = self._read(
            "SELECT image FROM rounds WHERE job_id = ? AND session = ? AND round = ?",
            (job_id, session, round),
        )
        return rows[0][0] if rows else None

    def events(self, job_id: int) -> list[dict[str, Any]]:
        rows = self._read(
            "SELECT at, kind, text FROM events WHERE job_id = ? ORDER BY at, id", (job_id,)
        )
        return [{"at": r[0], "kind": r[1], "text": r[2]} for r in rows]


def _interrupt_open_picks(conn: sqlite3.Connection, job_id: int) -> None:
    """The job's attempts left ``picking`` by a process that is gone are ``interrupted``."""
    conn.execute(
        "UPDATE picks SET status = ? WHERE job_id = ? AND status = ?",
        (PickStatus.INTERRUPTED, job_id, PickStatus.PICKING),
    )


def _job_dict(row: tuple[Any, ...]) -> dict[str, Any]:
    return {
        "id": row[0],
        "started_at": row[1],
        "finished_at": row[2],
        "state": row[3],
        "config": json.loads(row[4]),
        "summary": json.loads(row[5]) if row[5] else None,
        "reason": row[6],
        "owner": json.loads(row[7]) if row[7] else None,
        "sessions": row[8],
        "updated_at": row[9],
    }


def _pick_record(row: tuple[Any, ...]) -> PickRecord:
    values = list(row)
    values[15] = None if values[15] is None else tuple(json.loads(values[15]))
    return PickRecord(*values)
