"""A job's records: its row, each pick attempt (on record before the arm moves, updated the
moment its outcome is known), each round's frame and detections, its pauses and notes. Writes go
through :class:`~sorter_gui.cell.records_writer.RecordsWriter`: one the database refuses is kept
and the job pauses before the next motion until it is written."""

from __future__ import annotations

import logging
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from sorter_gui.cell.frame_jpeg import encode_jpeg
from sorter_gui.cell.job_control import JobControl
from sorter_gui.cell.job_events import PickOutcome, settled_text
from sorter_gui.cell.record_types import PickRecord, RecordOp, RoundRecord
from sorter_gui.cell.records import JobRecords, RecordsUnavailable
from sorter_gui.cell.records_owner import owner_of_this_process
from sorter_gui.cell.records_writer import RecordsWriter
from sorter_gui.cell.resume import pending_attempts, settle_pending
from sorter_gui.cell.tasks import PickTask
from sorter_gui.domain.states import JobEventKind, JobState, PickStatus, RecordedState, RoundKind
from sorter_gui.hardware.camera import Frame

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class JobRun:
    """Which job, and which run of it (a resume is the next session)."""

    job_id: int
    session: int


def pick_record(run: JobRun, outcome: PickOutcome) -> PickRecord:
    """The records' row of one pick attempt."""
    t = outcome.task
    return PickRecord(
        job_id=run.job_id,
        round=outcome.round,
        seq=outcome.seq,
        part=t.id,
        category=t.category_name,
        direction=t.direction,
        x_mm=t.pick[0],
        y_mm=t.pick[1],
        r_deg=t.r,
        status=outcome.status,
        error=outcome.error,
        seconds=outcome.seconds,
        session=run.session,
        angle_deg=t.detection.angle_deg,
        score=t.score,
        box=tuple(float(v) for v in t.detection.box_xyxy),  # type: ignore[arg-type]
    )


def round_record(
    run: JobRun, round: int, kind: RoundKind, frame: Frame, tasks: Sequence[PickTask], jpeg: int
) -> RoundRecord:
    """The records' row of one round's frame (``jpeg``: its JPEG quality, 0 for no image)."""
    height, width = frame.image.shape[:2]
    detections = [
        {
            "task": t.id,
            "box": [float(v) for v in t.detection.box_xyxy],
            "category": t.category_name,
            "direction": t.direction,
            "angle_deg": t.detection.angle_deg,
            "score": t.score,
            "x_mm": t.pick[0],
            "y_mm": t.pick[1],
        }
        for t in tasks
    ]
    return RoundRecord(
        run.job_id,
        run.session,
        round,
        kind,
        time.time(),
        frame.frame_id,
        int(width),
        int(height),
        detections,
        encode_jpeg(frame.image, jpeg),
    )


class JobRecorder:
    """``records`` None: nothing is written (the statuses are still tallied for the summary)."""

    def __init__(self, records: JobRecords | None, control: JobControl, jpeg_quality: int) -> None:
        self.records = records
        self.control = control
        self.jpeg_quality = jpeg_quality
        self.writer = RecordsWriter(records)
        self.job_id = 0
        self.session = 0
        self.settled: list[tuple[PickRecord, PickStatus]] = []
        self.statuses: dict[tuple[int, int, int], str] = {}  # (session, round, seq) → status

    @property
    def run(self) -> JobRun:
        return JobRun(self.job_id, self.session)

    @property
    def pending(self) -> int:
        return self.writer.pending

    def _waited(self, attempt: Any) -> Any:
        return self.control.wait_out(attempt, (RecordsUnavailable,), "records")

    def open(self, resume: int | None, config_snapshot: dict[str, Any]) -> None:
        if self.records is None:
            return
        records = self.records
        owner = owner_of_this_process()
        if resume is None:
            self.job_id = self._waited(lambda: records.start_job(config_snapshot, owner))
            return
        self.job_id = resume
        self.session = self._waited(lambda: records.resume_job(resume, owner))
        for p in self._read_picks():
            self.statuses[(p.session, p.round, p.seq)] = p.status
        log.info("resuming job %d (session %d)", self.job_id, self.session)

    def _read_picks(self) -> list[PickRecord]:
        assert self.records is not None
        records = self.records
        return self._waited(lambda: records.picks(self.job_id))

    def settle(self, tasks: Sequence[PickTask], radius_mm: float) -> None:
        """Settle the attempts the record left open against the parts seen now."""
        self.settled = settle_pending(pending_attempts(self._read_picks()), tasks, radius_mm)
        for rec, status in self.settled:
            self.statuses[(rec.session, rec.round, rec.seq)] = status
            self._put(RecordOp("pick", {"record": rec.with_status(status, rec.error)}))
        if self.settled:
            text = settled_text(self.settled)
            self.note(JobEventKind.SETTLED, f"resume: open attempts settled: {text}")

    def flush(self) -> None:
        """Before anything moves: everything kept is written (paused until it can be)."""
        writer = self.writer
        if not writer.pending:
            return

        def problem() -> RecordsUnavailable:
            return RecordsUnavailable(
                f"{writer.problem}; {writer.pending} write(s) kept, none lost"
            )

        def attempt() -> None:
            if writer.flush() is not None:
                raise problem()

        # a write already failed: show the pause now, not after the next busy timeout
        failing = problem() if writer.problem is not None else None
        self.control.wait_out(attempt, (RecordsUnavailable,), "records", failing=failing)

    def _put(self, op: RecordOp, durable: bool = False) -> None:
        """Write ``op`` now, or keep it; ``durable``: wait (paused) until it is written."""
        if not self.writer.put(op) and durable:
            self.flush()

    def note(self, kind: JobEventKind, text: str) -> None:
        event = {"job_id": self.job_id, "kind": kind, "text": text, "at": time.time()}
        self._put(RecordOp("event", event))

    def round(self, round: int, kind: RoundKind, frame: Frame, tasks: Sequence[PickTask]) -> None:
        if self.records is None:
            return
        record = round_record(self.run, round, kind, frame, tasks, self.jpeg_quality)
        self._put(RecordOp("round", {"record": record}))

    def state(self, state: RecordedState, reason: str) -> None:
        if self.records is not None and self.job_id:
            op = {"job_id": self.job_id, "state": state, "reason": reason, "at": time.time()}
            self._put(RecordOp("state", op))

    def pick(self, outcome: PickOutcome, durable: bool = False) -> None:
        self.statuses[(self.session, outcome.round, outcome.seq)] = outcome.status
        if self.records is None or not self.job_id:
            return
        self._put(RecordOp("pick", {"record": pick_record(self.run, outcome)}), durable)

    def close(self, state: JobState, summary: dict[str, Any], retry_interval_s: float) -> None:
        """The job's end on record; writes that could not be made are named in ``summary``."""
        summary["job_id"] = self.job_id
        if self.records is None:
            return
        if self.job_id:
            op = {"job_id": self.job_id, "state": state.value, "summary": summary}
            self._put(RecordOp("finish", {**op, "at": time.time()}))
            deadline = time.monotonic() + 2.0  # the database may be back in a moment
            while self.writer.pending and time.monotonic() < deadline:
                time.sleep(retry_interval_s)
                self.writer.flush()
        if self.writer.pending:
            summary["records_unwritten"] = self.writer.pending
            summary["records_kept_in"] = str(self.records.pending_path)
        self.writer.close()  # and this thread's connection
