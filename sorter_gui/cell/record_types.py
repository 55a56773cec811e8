"""The rows of the job records, as values: a pick attempt, a planned round, and the write
operation a journal keeps while the database refuses it."""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field, fields
from typing import Any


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
    session: int = 0
    angle_deg: float | None = None
    score: float | None = None
    box: tuple[float, float, float, float] | None = None

    @property
    def key(self) -> tuple[int, int, int, int]:
        return (self.job_id, self.session, self.round, self.seq)

    def with_status(self, status: str, error: str | None = None) -> PickRecord:
        return PickRecord(**{**asdict(self), "status": status, "error": error, "box": self.box})


PICK_FIELDS = tuple(f.name for f in fields(PickRecord))  # the picks table's columns, in order
PICK_SQL_COLUMNS = ", ".join(PICK_FIELDS)


@dataclass(frozen=True)
class RoundRecord:
    """The frame a round's picks were planned from. ``kind``: ``detect`` (the job's first
    frame) or ``verify`` (the verification after round - 1, which planned this round)."""

    job_id: int
    session: int
    round: int
    kind: str
    captured_at: float
    frame_id: int | None
    width: int
    height: int
    detections: list[dict[str, Any]] = field(default_factory=list)
    image: bytes | None = None  # JPEG


@dataclass(frozen=True)
class RecordOp:
    """One write, as data: kept and retried while the database is unavailable."""

    kind: str  # pick, state, finish, event, round
    args: dict[str, Any]

    def to_json(self) -> str:
        args = dict(self.args)
        if self.kind == "pick":
            args["record"] = asdict(args["record"])
        return json.dumps({"kind": self.kind, "args": args}, default=str)

    @staticmethod
    def from_json(line: str) -> RecordOp:
        data = json.loads(line)
        args = dict(data["args"])
        if data["kind"] == "pick":
            rec = dict(args["record"])
            rec["box"] = None if rec.get("box") is None else tuple(rec["box"])
            args["record"] = PickRecord(**rec)
        return RecordOp(str(data["kind"]), args)
