"""The simulated table kept beside the job records, so a job on the simulated cell can be
killed and resumed like one on a real table: the world is written (atomically) after every
grasp and release to ``<records>.world.json``, and read back when a job is resumed."""

from __future__ import annotations

from pathlib import Path

from sorter_gui.cell.records import JobRecords, RecordsError
from sorter_gui.hardware.backend import SimulatedTable


def world_path(records_path: Path) -> Path:
    return records_path.with_name(records_path.name + ".world.json")


def keep_world_beside(
    world: SimulatedTable, records: JobRecords, resume: int | None = None
) -> Path:
    """Persist ``world`` beside ``records`` from now on. ``resume``: first put the table back
    as the last job left it; that must be the job being resumed (the file holds the table of
    the latest job run on these records). Raises :class:`RecordsError`."""
    path = world_path(records.path)
    if resume is not None:
        latest = records.latest_job()
        if latest is not None and latest["id"] != resume:
            raise RecordsError(
                f"{path}: holds the simulated table of job {latest['id']}, not of job {resume}; "
                "only the latest job can be resumed on the simulated cell"
            )
        if not path.is_file():
            raise RecordsError(
                f"{path}: not found; job {resume} cannot be resumed on the simulated cell "
                "without the table it left"
            )
        try:
            world.load_state_file(path)
        except ValueError as exc:
            raise RecordsError(str(exc)) from None
    world.persist_to(path)
    return path
