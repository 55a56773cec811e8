"""``sorter-job``: one sorting job, headless, with progress lines and a JSON summary.

The config is ``--config``, else the user's config file, else the shipped simulated cell.
``--json``: the last line of output is one JSON object (parts found/left, picks, per category,
path lengths, phase times, ``drift``: each look checked against the table's fiducials and every
time the camera was found moved). ``--on-drift accept|stop``: what a camera that moved does
(default ``job.on_drift``; its ``pause`` stops here, with nobody to answer). A rotating log
file goes to the user's log folder. ``--resume [N]`` continues an interrupted, stopped or
faulted job (the latest by default); ``sorter-job history`` lists the jobs in the records
(``--job N``: one job's picks and events).
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import threading
import time
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

from sorter_gui import cli_common, paths
from sorter_gui.calibration.drift import DriftReading
from sorter_gui.cell.backends import CellParts, build_cell, force_sim, records_file
from sorter_gui.cell.frame_jpeg import encode_jpeg, marked_left
from sorter_gui.cell.history import job_data, job_table, jobs_data, jobs_table
from sorter_gui.cell.job import SortJob
from sorter_gui.cell.job_events import PickOutcome, PlannedRound, settled_text
from sorter_gui.cell.job_settings import JobSettings
from sorter_gui.cell.planner_service import plan_function
from sorter_gui.cell.record_types import PickRecord
from sorter_gui.cell.records import JobRecords, RecordsError
from sorter_gui.cell.sim_table import keep_world_beside
from sorter_gui.cell.tasks import PickTask
from sorter_gui.cli_common import integer
from sorter_gui.config import ConfigError
from sorter_gui.domain.arm import ArmError, ArmRecovery, PickParams, Pose
from sorter_gui.domain.states import RESUMABLE_STATES, JobState, PickStatus, RecordedState
from sorter_gui.fileio import atomic_write_bytes
from sorter_gui.hardware.arm import Arm
from sorter_gui.hardware.backend import KnowsTruth, SimulatedTable
from sorter_gui.hardware.camera import Camera, CameraError, Frame
from sorter_gui.hardware.exit_guard import ExitGuard, ExitSignal, signal_name
from sorter_gui.log import setup_logging
from sorter_gui.user_config import load_config

log = logging.getLogger(__name__)
PROG = "sorter-job"


class DirectArm:
    """The CLI's arm lane: direct calls, one at a time."""

    def __init__(self, arm: Arm) -> None:
        self.arm = arm
        self._lock = threading.Lock()

    def pick_and_place(self, pick: Pose, drop: Pose, params: PickParams) -> None:
        with self._lock:
            self.arm.pick_and_place(pick, drop, params)

    def push(self, start: Pose, end: Pose, approach_z_mm: float) -> None:
        with self._lock:
            self.arm.push(start, end, approach_z_mm)

    def move_clear(self, target: Pose) -> None:
        with self._lock:
            self.arm.move_clear(target)

    def pose(self) -> Pose:
        with self._lock:
            return self.arm.pose()

    def reconnect(self) -> ArmRecovery:
        with self._lock:
            return self.arm.reconnect()


def direct_capture(camera: Camera, timeout_s: float = 10.0):
    def capture(after_s: float) -> Frame:
        deadline = time.monotonic() + timeout_s
        while True:
            frame = camera.grab(timeout_s=max(0.1, deadline - time.monotonic()))
            if frame.timestamp_s >= after_s:
                return frame
            if time.monotonic() > deadline:
                raise TimeoutError(f"no frame newer than the request within {timeout_s:.0f} s")

    return capture


class Progress:
    """The job's events as progress lines (a job's ``listener``). ``frames``: the folder where
    the frame of a job that needs an operator is saved, its parts left marked (None: not
    saved; the records keep it too)."""

    def __init__(self, out=sys.stdout, frames: Path | None = None) -> None:
        self.out = out
        self.frames = frames
        self.left_frame_file: Path | None = None

    def _say(self, text: str) -> None:
        print(text, file=self.out, flush=True)

    def state_changed(self, state: JobState, reason: str) -> None:
        line = f"[{state.value}]" + (f" {reason}" if reason else "")
        if line != getattr(self, "_last_state", None):  # a retry that ends as it began: once
            self._say(line)
        self._last_state = line

    def detected(self, round: int, frame: Frame, tasks: Sequence[PickTask]) -> None:
        self._say(f"frame {frame.frame_id}: {len(tasks)} parts")

    def planned(self, plan: PlannedRound) -> None:
        result = plan.result
        self._say(
            f"plan ({result.method}): {len(plan.tasks)} picks, {result.length:.0f} mm, "
            f"{result.generations} generations"
        )

    def pick_changed(self, outcome: PickOutcome) -> None:
        if outcome.status == PickStatus.PICKING:
            return
        t = outcome.task
        self._say(
            f"  {outcome.seq:3d}. {t.id:8s} {t.category_name:12s} d{t.direction} "
            f"at ({t.pick[0]:6.1f}, {t.pick[1]:6.1f}) r {t.r:6.1f}: {outcome.status}"
            + (f" ({outcome.error})" if outcome.error else "")
        )

    def verified(self, round: int, frame: Frame, remaining: Sequence[PickTask]) -> None:
        self._say(f"verify: {len(remaining)} parts left")

    def needs_operator(self, frame: Frame, left: Sequence[dict]) -> None:
        self._say(f"needs operator: {len(left)} part(s) left")
        for e in left:
            by = f" (by {e['by']})" if e.get("by") else ""
            self._say(
                f"  {e['id']} {e['part']} at ({e['x_mm']}, {e['y_mm']}) mm: {e['reason']}{by}"
            )
        if self.frames is None:
            return
        name = f"{time.strftime('%Y%m%d-%H%M%S')}-frame{frame.frame_id}.jpg"
        data = encode_jpeg(marked_left(frame.image, left), 90)
        if data is not None:
            try:
                self.left_frame_file = atomic_write_bytes(self.frames / name, data)
            except OSError as exc:
                log.error("cannot save the frame of the parts left: %s", exc)

    def drift_checked(self, frame: Frame, reading: DriftReading) -> None:
        if reading.moved or not reading.sure:
            self._say(f"frame {frame.frame_id}: {reading.describe()}")

    def resumed(self, job_id: int, session: int, settled: Sequence[tuple[PickRecord, str]]) -> None:
        text = settled_text(settled) or "none open"
        self._say(f"resuming job {job_id} (run {session + 1}): earlier attempts settled: {text}")


def build_parser() -> argparse.ArgumentParser:
    p = cli_common.make_parser(
        PROG,
        "Run one sorting job headless, with progress lines and a summary. Files go to the "
        f"user's folders: job records to {paths.records_file()} (unless the config sets "
        f"job.records), the log to {paths.log_file(PROG)}.",
        config_help=f"config TOML (default: {paths.config_file()} if it exists, else the "
        "shipped simulated cell)",
        epilog=f"the jobs done so far: {PROG} history [--json] [--job N] (see {PROG} history -h)",
    )
    p.add_argument("--sim", action="store_true", help="use the simulated camera and arm")
    p.add_argument("--json", action="store_true", help="print the summary as one JSON line last")
    p.add_argument(
        "--scene",
        type=Path,
        default=None,
        metavar="FILE",
        help="with --sim: sort the table saved in FILE (python -m sorter_gui.sim table "
        "--save-scene FILE)",
    )
    p.add_argument("--no-records", action="store_true", help="do not write the job database")
    p.add_argument(
        "--serve",
        action="store_true",
        help="wait for the line's commands over OPC UA ([opcua] endpoint; needs the [line] extra)",
    )
    p.add_argument(
        "--on-drift",
        choices=("accept", "stop"),
        default=None,
        help="the camera moved since calibration (its fiducials seen off): accept the "
        "measured shift and go on, or stop the job to recalibrate (default: job.on_drift; "
        "with no operator here its 'pause' stops)",
    )
    p.add_argument(
        "--resume",
        nargs="?",
        type=int,
        const=LATEST,
        default=None,
        metavar="JOB",
        help="continue an interrupted, stopped or faulted job (default: the latest job)",
    )
    return p


LATEST = -1


def build_history_parser() -> argparse.ArgumentParser:
    p = cli_common.make_parser(
        f"{PROG} history",
        "List the jobs in the job records, newest first (the file is only read).",
        config_help="config TOML whose job.records to read (default as for sorter-job)",
    )
    p.add_argument("--records", type=Path, default=None, help="records file (default job.records)")
    p.add_argument(
        "--job", type=integer(1), default=None, metavar="N", help="one job's picks and events"
    )
    p.add_argument(
        "--limit", type=integer(1, 100_000), default=50, metavar="N", help="at most N jobs"
    )
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")
    return p


def history_main(argv: Sequence[str]) -> int:
    args = build_history_parser().parse_args(argv)
    setup_logging(logging.WARNING)
    try:
        path = args.records or records_file(load_config(args.config)[0])
        records = JobRecords(path, writable=False)
        if args.job is None:
            data: object = jobs_data(records, args.limit)
            text = jobs_table(data)  # type: ignore[arg-type]
        else:
            try:
                data = job_data(records, args.job)
            except KeyError:
                raise RecordsError(f"{path}: no job {args.job} (see sorter-job history)") from None
            text = job_table(data)  # type: ignore[arg-type]
    except (ConfigError, OSError) as exc:
        print(f"sorter-job history: {exc}", file=sys.stderr)
        return 2
    print(json.dumps(data, default=str) if args.json else text)
    return 0


def prepare_resume(records: JobRecords, wanted: int | None) -> int | None:
    """Mark the jobs of processes that are gone ``interrupted``; say so when the latest one is
    and no resume was asked for; with ``wanted``, the id of the job to resume (checked)."""
    records.mark_interrupted()
    latest = records.latest_job()
    if wanted is None:
        if latest is not None and latest["state"] == RecordedState.INTERRUPTED:
            print(
                f"sorter-job: job {latest['id']} was interrupted ({latest['reason']}); "
                "resume it with: sorter-job --resume (starting a new job now)",
                file=sys.stderr,
            )
        return None
    if latest is None:
        raise RecordsError(f"{records.path}: no job to resume")
    job_id = latest["id"] if wanted == LATEST else wanted
    try:
        state = records.job(job_id)["state"]
    except KeyError:
        raise RecordsError(f"{records.path}: no job {job_id} to resume") from None
    if state not in RESUMABLE_STATES:
        raise RecordsError(
            f"{records.path}: job {job_id} is {state}; only an interrupted, stopped or faulted "
            "job can be resumed"
        )
    return job_id


def run_job(
    parts: CellParts, records: JobRecords | None, listener: object, resume: int | None = None
) -> dict:
    """Run one job on ``parts``; ``listener``: an object with methods named as the job's
    events (:class:`~sorter_gui.cell.job_events.JobEvents`), connected to them."""
    camera, arm = parts.camera, parts.arm
    camera.open()
    guard = ExitGuard(arm.emergency_stop).install()  # SIGTERM/SIGHUP/SIGINT: arm stopped first
    try:
        arm.connect()
        try:
            job = SortJob(
                headless(parts.job_settings()),
                capture=direct_capture(camera),
                detect=parts.detector.detect,
                plan_fn=plan_function(parts.config.planner),
                arm=DirectArm(arm),
                listener=listener,
                records=records,
                resume=resume,
            )
            return run_interruptibly(job, arm)
        finally:
            arm.close()
    finally:
        guard.uninstall()
        camera.close()


def headless(settings: JobSettings) -> JobSettings:
    """No operator to answer a pause for a camera that moved: the job stops for it instead."""
    return replace(settings, on_drift="stop") if settings.on_drift == "pause" else settings


ARM_RETRY_S = 5.0


def run_interruptibly(job: SortJob, arm: Arm) -> dict:
    """Run the job in a worker thread while the main thread only waits, so Ctrl+C lands in that
    wait (never inside a lock or an event the job or the driver is using) and then stops the
    job and emergency-stops the arm at once, not after the current motion."""
    outcome: dict = {}
    ended = threading.Event()

    def work() -> None:
        try:
            outcome["summary"] = job.run()
        except BaseException as exc:  # handed to the main thread
            outcome["error"] = exc
        finally:
            ended.set()

    worker = threading.Thread(target=work, name="sorter-job", daemon=True)
    worker.start()
    paused_since: float | None = None
    try:
        while not ended.wait(0.1):
            # nobody here to press Resume: a job paused for the arm (a lost link, an alarm)
            # tries to reconnect every ARM_RETRY_S seconds
            if job.state is JobState.PAUSED and job.reason.startswith("arm"):
                paused_since = paused_since or time.monotonic()
                if time.monotonic() - paused_since >= ARM_RETRY_S:
                    paused_since = None
                    job.resume()
            else:
                paused_since = None
    except KeyboardInterrupt as exc:  # Ctrl+C, or the exit guard's SIGTERM / SIGHUP
        job.interrupt(exc.why if isinstance(exc, ExitSignal) else "interrupted by Ctrl+C (SIGINT)")
        arm.emergency_stop()
        # an Event, not Thread.join: a join cut short by KeyboardInterrupt can return at once
        # afterwards, and the job's last records would be lost with the process
        ended.wait(10.0)
        raise
    if "error" in outcome:
        raise outcome["error"]
    return outcome["summary"]


def table_clear(summary: dict, world: SimulatedTable | None = None) -> bool:
    """Did the job end with a clear table? On the simulated cell the world knows the truth, so
    a detector that misses parts fails visibly (``sim_parts_on_table`` in the summary)."""
    clear = summary["state"] == JobState.DONE and summary["parts_left"] == 0
    if isinstance(world, KnowsTruth):
        summary["sim_truth"] = world.sim_truth()
    if world is not None:
        # strangers stay on the table by design: only the catalogue's parts make it not clear
        on_table = (
            sum(1 for e in summary["sim_truth"]["left"] if e["reason"] != "stranger")
            if "sim_truth" in summary
            else len(world.parts)
        )
        summary["sim_parts_on_table"] = on_table
        if on_table:
            print(
                f"sorter-job: {on_table} part(s) are still on the simulated table "
                f"(the detector saw {summary['parts_left']})",
                file=sys.stderr,
            )
            return False
    return clear


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:1] == ["history"]:
        return history_main(argv[1:])
    args = build_parser().parse_args(argv)
    try:
        log_file = cli_common.log_file(args, PROG, by_default=True)
    except cli_common.UsageError as exc:
        return cli_common.fail(PROG, exc)
    level = cli_common.log_level(args, logging.WARNING if args.json else logging.INFO)
    try:
        config, source = load_config(args.config)
        if args.sim:
            config = force_sim(config)
        if args.on_drift is not None:
            config = config.model_copy(
                update={"job": config.job.model_copy(update={"on_drift": args.on_drift})}
            )
        if args.scene is not None:
            if not args.sim:
                raise ConfigError("--scene needs --sim (a scene is a simulated table)")
            config = config.model_copy(
                update={"sim": config.sim.model_copy(update={"scene": args.scene})}
            )
        setup_logging(level, log_file)
        parts = build_cell(config)
        records = None if args.no_records else JobRecords(records_file(config))
        resume = None
        if records is not None:
            resume = prepare_resume(records, args.resume)
            if parts.world is not None:
                keep_world_beside(parts.world, records, resume)
        elif args.resume is not None:
            raise ConfigError("--resume needs the job records (leave out --no-records)")
        # where files go, once the cell is up (a bad config or records file stays one line)
        where = "off" if records is None else records.path
        print(
            f"{PROG}: config {source.describe()}; records {where}; log file {log_file}",
            file=sys.stderr,
        )
        if args.serve:
            # deferred: asyncua takes about a second to import, and only --serve needs it
            try:
                from sorter_gui.cell.opcua_serve import OpcuaError, serve
            except ImportError as exc:
                raise ConfigError(
                    f"--serve needs the OPC UA server ({exc}): pip install 'sorter_gui[line]'"
                ) from None

            try:
                return serve(parts, records)
            except OpcuaError as exc:
                raise ConfigError(str(exc)) from None
        frames = None if records is None else records.path.parent / "needs-operator"
        progress = Progress(sys.stderr if args.json else sys.stdout, frames)
        summary = run_job(parts, records, progress, resume)
        if progress.left_frame_file is not None and "left_frame" in summary:
            summary["left_frame"]["file"] = str(progress.left_frame_file)
    except (ConfigError, CameraError, ArmError, OSError, KeyError) as exc:
        print(f"sorter-job: {exc}", file=sys.stderr)
        return 2
    except MemoryError:
        print(
            "sorter-job: not enough memory for the configured sizes "
            "(camera.width x camera.height, sim.parts)",
            file=sys.stderr,
        )
        return 2
    except KeyboardInterrupt as exc:  # Ctrl+C, or the exit guard's SIGTERM / SIGHUP
        signame = f": {signal_name(exc.signum)}" if isinstance(exc, ExitSignal) else ""
        print(f"sorter-job: interrupted (arm emergency-stopped){signame}", file=sys.stderr)
        return exc.exit_code if isinstance(exc, ExitSignal) else 130
    clear = table_clear(summary, parts.world)
    if args.json:
        print(json.dumps(summary))
    else:
        p = summary["picks"]
        print(
            f"{summary['state']}: {summary['parts_found']} found, {summary['parts_left']} left; "
            f"picks done {p['done']}, failed {p['failed']}, retried {p['retried']}; path "
            f"{summary['path_mm']['planned']:.0f} mm planned vs "
            f"{summary['path_mm']['detection_order']:.0f} mm in detection order"
        )
    return 0 if clear else 1


if __name__ == "__main__":
    raise SystemExit(main())
