"""Job history from the records: the rows ``sorter-job history`` prints and the window's history
view shows, as plain data (JSON-ready), text tables and CSV."""

from __future__ import annotations

import csv
import io
import time
from dataclasses import asdict
from typing import Any

from sorter_gui.cell.record_types import PICK_FIELDS, PickRecord
from sorter_gui.cell.records import JobRecords
from sorter_gui.cell.records_owner import seen_as_left
from sorter_gui.domain.states import PickStatus

# the record's columns a reader is shown, the run first
PICK_COLUMNS = (
    "session",
    *(c for c in PICK_FIELDS if c not in ("job_id", "session", "angle_deg", "box")),
)


def when(t: float | None) -> str:
    return "—" if t is None else time.strftime("%Y-%m-%d %H:%M:%S", time.localtime(t))


def duration(job: dict[str, Any]) -> str:
    end = job.get("finished_at") or job.get("updated_at")
    if end is None or job.get("started_at") is None:
        return "—"
    s = round(end - job["started_at"])
    return f"{s // 60}:{s % 60:02d}"


def counts_text(picks: dict[str, int]) -> str:
    order = (
        PickStatus.DONE,
        PickStatus.MISSED,
        PickStatus.FAILED,
        PickStatus.ABORTED,
        PickStatus.INTERRUPTED,
        PickStatus.PICKED,
        PickStatus.PICKING,
    )
    known = [f"{picks[k]} {k}" for k in order if picks.get(k)]
    known += [f"{n} {k}" for k, n in sorted(picks.items()) if k not in order and n]
    return ", ".join(known) or "no picks"


def jobs_data(records: JobRecords, limit: int | None = None) -> list[dict[str, Any]]:
    return records.jobs(limit)


def job_data(records: JobRecords, job_id: int) -> dict[str, Any]:
    """One job: its row, every pick attempt, its events and its frames (without images)."""
    job = records.job(job_id)
    job = seen_as_left(job, job.get("owner"))
    job.pop("config", None)
    return {
        "job": job,
        "picks": [asdict(p) for p in records.picks(job_id)],
        "events": records.events(job_id),
        "rounds": [
            {k: v for k, v in asdict(r).items() if k != "image"} for r in records.rounds(job_id)
        ],
    }


def jobs_table(jobs: list[dict[str, Any]]) -> str:
    lines = [f"{'job':>5}  {'state':11s}  {'started':19s}  {'took':>6}  {'runs':>4}  picks"]
    for j in jobs:
        lines.append(
            f"{j['id']:>5}  {j['state']:11s}  {when(j['started_at']):19s}  {duration(j):>6}  "
            f"{j['sessions']:>4}  {counts_text(j['picks'])}"
            + (f"  ({j['reason']})" if j.get("reason") else "")
        )
    return "\n".join(lines)


def job_table(data: dict[str, Any]) -> str:
    job = data["job"]
    lines = [
        f"job {job['id']}: {job['state']}" + (f" ({job['reason']})" if job.get("reason") else ""),
        f"started {when(job['started_at'])}, finished {when(job['finished_at'])}, "
        f"{job['sessions']} run(s)",
        "",
        f"{'run':>3} {'rnd':>3} {'seq':>3}  {'part':8s} {'category':12s} dir "
        f"{'x mm':>7} {'y mm':>7} {'r deg':>6}  {'status':11s} {'s':>5}",
    ]
    for p in data["picks"]:
        lines.append(
            f"{p['session']:>3} {p['round']:>3} {p['seq']:>3}  {p['part']:8s} "
            f"{p['category']:12s} d{p['direction']}  {p['x_mm']:7.1f} {p['y_mm']:7.1f} "
            f"{p['r_deg']:6.1f}  {p['status']:11s} {p['seconds']:5.2f}"
            + (f"  {p['error']}" if p.get("error") else "")
        )
    if data["events"]:
        lines += ["", "events:"]
        lines += [f"  {when(e['at'])}  {e['kind']:11s} {e['text']}" for e in data["events"]]
    return "\n".join(lines)


def picks_csv(picks: list[PickRecord]) -> str:
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(PICK_COLUMNS)
    for p in picks:
        row = asdict(p)
        writer.writerow(["" if row[c] is None else row[c] for c in PICK_COLUMNS])
    return out.getvalue()
