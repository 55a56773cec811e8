"""The job's way to its records: every write is tried at once; one that fails is kept, in memory
and in a journal beside the database, and written in order once the database is back.

The job asks :meth:`RecordsWriter.flush` before anything moves; while it reports a problem the
job waits, paused with that reason. So a locked, read-only or vanished database pauses a job, it
never faults one after parts have moved, and nothing the job did is lost: a process killed while
writes are kept leaves them in the journal, and the next :class:`JobRecords` writes them.
"""

from __future__ import annotations

import logging

from sorter_gui.cell.record_types import RecordOp
from sorter_gui.cell.records import JobRecords, RecordsUnavailable

log = logging.getLogger(__name__)

UNJOURNALED = ("round",)  # frames are kept in memory only (large, and not the job's outcome)


class RecordsWriter:
    def __init__(self, records: JobRecords | None) -> None:
        self.records = records
        self._pending: list[RecordOp] = []
        self._journaled = 0  # how many of the oldest pending ops are in the journal file
        self._journal_used = False
        self.problem: str | None = None
        self.failures = 0

    @property
    def pending(self) -> int:
        """Writes kept, not yet in the database."""
        return len(self._pending)

    def put(self, op: RecordOp) -> bool:
        """Queue ``op`` and write everything queued; False (kept for later) when the database
        is unavailable."""
        if self.records is None:
            return True
        self._pending.append(op)
        return self.flush() is None

    def flush(self) -> str | None:
        """Write what is queued, oldest first; None when all is written, else the problem."""
        if self.records is None:
            return None
        while self._pending:
            op = self._pending[0]
            try:
                self.records.apply(op)
            except RecordsUnavailable as exc:
                if self.problem is None:
                    log.error("job records: %s (%d write(s) kept)", exc, len(self._pending))
                self.problem = str(exc)
                self.failures += 1
                self._journal_new()
                return self.problem
            self._pending.pop(0)
            self._journaled = max(0, self._journaled - 1)
        if self._journal_used:
            self.records.clear_journal()
            self._journal_used = False
        if self.problem is not None:
            log.info("job records: writing again")
        self.problem = None
        return None

    def _journal_new(self) -> None:
        assert self.records is not None
        new = self._pending[self._journaled :]
        if not new:
            return
        keep = [op for op in new if op.kind not in UNJOURNALED]
        if not keep or self.records.journal(keep):
            self._journaled = len(self._pending)
            self._journal_used = self._journal_used or bool(keep)

    def close(self) -> None:
        """The job's thread is done with the database: close its connection. Writes still
        kept are in the journal (when it could be written), for the next start."""
        if self.records is None:
            return
        if self._pending:
            log.error(
                "job records: %d write(s) could not be made; %s",
                len(self._pending),
                f"kept in {self.records.pending_path}"
                if self._journal_used
                else "lost with this process (the journal could not be written either)",
            )
        self.records.close()
