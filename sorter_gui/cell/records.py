"""Job records in SQLite: one row per job, one row per pick attempt.

A connection per thread (sqlite3 connections must not cross threads); every write is its own
transaction, so a crash mid-job leaves the rows written so far and no half rows.
"""

from __future__ import annotations

import json
import logging
import sqlite3
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

log = logging.getLogger(__name__)

SCHEMA = """
CREATE TABLE IF NOT EXISTS jobs (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    started_at REAL NOT NULL,
    finished_at REAL,
    state TEXT NOT NULL,
    config TEXT NOT NULL,
    summary TEXT
);
CREATE TABLE IF NOT EXISTS picks (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    job_id INTEGER NOT NULL REFERENCES jobs(id),
    round INTEGER NOT NULL,
    seq INTEGER NOT NULL,
    part TEXT NOT NULL,
    category TEXT NOT NULL,
    direction INTEGER NOT NULL,
    x_mm REAL NOT NULL,
    y_mm REAL NOT NULL,
    r_deg REAL NOT NULL,
    status TEXT NOT NULL,
    error TEXT,
    seconds REAL NOT NULL,
    recorded_at REAL NOT NULL
);
CREATE INDEX IF NOT EXISTS picks_job ON picks(job_id);
"""


@dataclass(frozen=True)
class PickRecord:
    job_id: int
    round: int
    seq: int
    part: str
    category: str
    direction: int
    x_mm: float
    y_mm: float
    r_deg: float
    status: str
    error: str | None
    seconds: float


class JobRecords:
    """The job database at ``path`` (created with its folder on first use)."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self._local = threading.local()
        self._connect()  # fail early, in the constructing thread, on an unusable path

    def _connect(self) -> sqlite3.Connection:
        conn: sqlite3.Connection | None = getattr(self._local, "conn", None)
        if conn is None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            try:
                conn = sqlite3.connect(self.path, timeout=5.0)
                conn.executescript(SCHEMA)
            except sqlite3.Error as exc:
                raise OSError(f"{self.path}: cannot open job records database: {exc}") from None
            self._local.conn = conn
        return conn

    def close(self) -> None:
        conn = getattr(self._local, "conn", None)
        if conn is not None:
            conn.close()
            self._local.conn = None

    def start_job(self, config: dict[str, Any]) -> int:
        conn = self._connect()
        with conn:
            cur = conn.execute(
                "INSERT INTO jobs (started_at, state, config) VALUES (?, ?, ?)",
                (time.time(), "running", json.dumps(config, default=str)),
            )
        return int(cur.lastrowid or 0)

    def add_pick(self, record: PickRecord) -> None:
        conn = self._connect()
        with conn:
            conn.execute(
                "INSERT INTO picks (job_id, round, seq, part, category, direction, x_mm, y_mm,"
                " r_deg, status, error, seconds, recorded_at)"
                " VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                (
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
                    time.time(),
                ),
            )

    def finish_job(self, job_id: int, state: str, summary: dict[str, Any]) -> None:
        conn = self._connect()
        with conn:
            conn.execute(
                "UPDATE jobs SET finished_at = ?, state = ?, summary = ? WHERE id = ?",
                (time.time(), state, json.dumps(summary, default=str), job_id),
            )

    def job(self, job_id: int) -> dict[str, Any]:
        row = (
            self._connect()
            .execute(
                "SELECT id, started_at, finished_at, state, config, summary FROM jobs WHERE id = ?",
                (job_id,),
            )
            .fetchone()
        )
        if row is None:
            raise KeyError(f"no job {job_id} in {self.path}")
        return {
            "id": row[0],
            "started_at": row[1],
            "finished_at": row[2],
            "state": row[3],
            "config": json.loads(row[4]),
            "summary": json.loads(row[5]) if row[5] else None,
        }

    def job_ids(self) -> list[int]:
        return [r[0] for r in self._connect().execute("SELECT id FROM jobs ORDER BY id")]

    def picks(self, job_id: int) -> list[PickRecord]:
        rows = self._connect().execute(
            "SELECT job_id, round, seq, part, category, direction, x_mm, y_mm, r_deg, status,"
            " error, seconds FROM picks WHERE job_id = ? ORDER BY id",
            (job_id,),
        )
        return [PickRecord(*row) for row in rows]
