"""Soak: many simulated sorting jobs with injected faults and real process kills; prints a
markdown table.

    .venv/bin/python benchmarks/soak.py [--jobs 8] [--killed 6] [--seed 1] [--time-scale 0.03]

Two kinds of job, each on a fresh simulated table (random seed, 4-10 parts) with its own SQLite
records file:

- window jobs: the real operator window (offscreen) drives a ``JobService`` job from its Start
  button while faults are injected at random moments: the camera unplugged after a pick until
  1.5-3 s after the round's last one (the verification finds no camera); the records locked
  by another connection for 1-4 s after a pick (writes wait up to the 2 s busy timeout, then
  the job pauses); the simulated arm's link dropped after a pick (every later call raises
  ``ArmLinkError``; the job pauses, and the operator's Resume reconnects). The GUI thread's
  event-loop lag is probed all the while (a zero-timer posted every 2 ms; the worst stall is
  the longest it waited).
- killed jobs: ``sorter-job`` processes killed with a random signal (SIGKILL, SIGTERM or SIGINT)
  after a random number of picks, sometimes killed again after the restart, then resumed with
  ``sorter-job --resume`` until the job is done.

Every table is the kind one (``[sim] table = "apart"``, not the simulated cell's hostile
default): a job there ends with the table clear, so a part left or binned twice is the fault's
doing, and the figures compare with earlier rounds'. After each job the simulated table (the
world itself, or the state the process left beside the records) and the records are compared:
a part in a bin with no ``done`` pick is a pick *lost*; a part with more than one ``done`` pick,
or a ``done`` pick of no part, is *duplicated*.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import random
import signal
import sqlite3
import subprocess
import sys
import tempfile
import threading
import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
# the fault injectors are the test suite's (tests/support.py): run from a checkout
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from PySide6.QtCore import QEventLoop, Qt, QTimer
from PySide6.QtWidgets import QApplication
from support import UnpluggableCamera, records_locked

from sorter_gui.cell.backends import build_cell
from sorter_gui.cell.services import CellServices, make_services
from sorter_gui.config import save_toml
from sorter_gui.domain.states import JobState, PickStatus
from sorter_gui.sim import make_scene
from sorter_gui.sim.arm import SimArm
from sorter_gui.sim.cell_config import job_budget_s, pick_seconds, sim_config
from sorter_gui.widgets.main_window import MainWindow

SLOT_S = 0.002
CLI = [sys.executable, "-m", "sorter_gui.cell.job_cli"]
KILLS = (signal.SIGKILL, signal.SIGTERM, signal.SIGINT)


@dataclass
class Tally:
    jobs: int = 0
    parts: int = 0
    done_picks: int = 0
    lost: int = 0
    duplicated: int = 0
    left_on_table: int = 0
    unfinished: int = 0
    injected: Counter = field(default_factory=Counter)
    noticed: Counter = field(default_factory=Counter)
    recovered: Counter = field(default_factory=Counter)


def inject_arm_link_fault(services: CellServices) -> bool:
    """Drop the simulated arm's link mid-job (``SimArm.drop_link``); False when the cell's arm
    is not a simulated one. The job pauses for the operator; the soak presses Resume half a
    second later."""
    arm = services.parts.arm
    if not isinstance(arm, SimArm):
        return False
    arm.drop_link()
    return True


def check_records(records: Path, scene_parts, in_bins: list[str]) -> tuple[int, int, int]:
    """(done picks, lost, duplicated) of the one job in ``records`` against the table."""
    with sqlite3.connect(records) as conn:
        rows = conn.execute("SELECT x_mm, y_mm, status FROM picks").fetchall()
    done = [(x, y) for x, y, status in rows if status == PickStatus.DONE]
    per_part: Counter = Counter()
    unmatched = 0
    for x, y in done:
        nearest = min(scene_parts, key=lambda p: math.dist(p.center, (x, y)))
        if math.dist(nearest.center, (x, y)) <= 6.0:
            per_part[nearest.id] += 1
        else:
            unmatched += 1
    lost = sum(1 for pid in in_bins if per_part[pid] == 0)
    duplicated = sum(n - 1 for n in per_part.values() if n > 1) + unmatched
    return len(done), lost, duplicated


# --- window jobs -----------------------------------------------------------------------------


class LagProbe:
    """How late a zero-timer posted every SLOT_S runs in the GUI thread (uniform in time)."""

    def __init__(self) -> None:
        self.lags: list[float] = []
        self.measuring = False  # only while a job runs (not while windows open and close)
        self._due = time.perf_counter()
        self._timer = QTimer()
        self._timer.setTimerType(Qt.TimerType.PreciseTimer)
        self._timer.setInterval(round(SLOT_S * 1000))
        self._timer.timeout.connect(self._post)
        self._timer.start()

    def _post(self) -> None:
        slot = self._due
        self._due = slot + SLOT_S
        QTimer.singleShot(0, lambda: self._fired(slot))

    def _fired(self, posted: float) -> None:
        now = time.perf_counter()
        slot = posted
        while self.measuring and slot <= now:
            self.lags.append(now - slot)
            slot += SLOT_S
        self._due = max(self._due, now)

    def stop(self) -> None:
        self._timer.stop()


def spin_until(condition, timeout_s: float) -> bool:
    loop = QEventLoop()
    check = QTimer()
    check.timeout.connect(lambda: condition() and loop.quit())
    check.start(20)
    QTimer.singleShot(int(timeout_s * 1000), loop.quit)
    loop.exec()
    check.stop()
    return bool(condition())


def window_job(index: int, rng: random.Random, args, tally: Tally, probe: LagProbe) -> None:
    tmp = Path(tempfile.mkdtemp(prefix=f"soak-window-{index}-"))
    n = rng.randint(4, 10)
    seed = rng.randint(0, 10**6)
    config = sim_config(
        tmp / "jobs.sqlite", parts=n, time_scale=args.time_scale, seed=seed, table="apart"
    )
    parts = build_cell(config)
    camera = UnpluggableCamera(parts.camera)
    parts.camera = camera
    services = make_services(parts, None, preview_width=640)
    services.job.capture_timeout_s = 1.0
    window = MainWindow(services)
    window.resize(1200, 800)
    window.show()
    services.start()
    faults = rng.sample(["camera", "records", "arm-link"], k=rng.randint(1, 3))
    plan = {kind: rng.randint(1, max(1, n - 1)) for kind in faults}  # after that many picks
    picked = [0]
    finished: list[dict] = []
    lockers: list[threading.Thread] = []
    release = threading.Event()

    def hold_lock(seconds: float) -> None:
        with records_locked(config.job.records):
            release.wait(seconds)

    def on_pick(outcome) -> None:
        if outcome.status != PickStatus.PICKED:
            return
        picked[0] += 1
        if plan.get("records") == picked[0]:
            tally.injected["records locked"] += 1
            t = threading.Thread(target=hold_lock, args=(rng.uniform(1.0, 4.0),), daemon=True)
            t.start()
            lockers.append(t)
        if plan.get("camera") == picked[0]:
            # gone until 1.5-3 s after the round's last pick: the verification finds no camera
            tally.injected["camera unplugged"] += 1
            rest = (n - picked[0]) * pick_seconds(parts.arm, config)
            camera.unplug(rest + rng.uniform(1.5, 3.0))
        if plan.get("arm-link") == picked[0] and inject_arm_link_fault(services):
            tally.injected["arm link dropped"] += 1

    services.job.pick_changed.connect(on_pick)
    services.job.finished.connect(finished.append)
    paused_kinds: set[str] = set()

    def on_state(state, reason) -> None:
        if state == JobState.PAUSED:
            paused_kinds.add(reason.split(":")[0])
            if reason.startswith("arm"):  # the operator, once the arm is back, presses Resume
                QTimer.singleShot(500, services.job.resume)

    services.job.state_changed.connect(on_state)
    before = Counter(tally.injected)
    try:
        if not spin_until(lambda: window.view.frames_shown > 0, 30):
            raise RuntimeError("no frames")
        probe.measuring = True
        window.job_panel.start_button.click()
        spin_until(lambda: bool(finished), job_budget_s(parts.arm, config, n, slack_s=60))
    finally:
        probe.measuring = False
        release.set()
        for t in lockers:
            t.join(5)
        window.close()
        services.shutdown()
        window.deleteLater()
        QApplication.processEvents()
    summary = finished[0] if finished else {"state": "unfinished"}
    injected_here = set(tally.injected - before)
    world = parts.world
    in_bins = [p.id for items in world.bin_contents.values() for p in items]
    scene = make_scene(seed, n).parts
    done, lost, duplicated = check_records(config.job.records, scene, in_bins)
    clean = summary["state"] == JobState.DONE and not world.parts and not lost and not duplicated
    for kind, reason in (
        ("camera unplugged", "camera"),
        ("records locked", "records"),
        ("arm link dropped", "arm"),
    ):
        if kind not in injected_here:
            continue
        if any(k.startswith(reason) for k in paused_kinds):  # the job paused for it
            tally.noticed[kind] += 1
        if clean:
            tally.recovered[kind] += 1
    record(tally, n, done, lost, duplicated, len(world.parts), summary["state"] == JobState.DONE)


# --- killed jobs ------------------------------------------------------------------------------


def run_until_picks(cmd: list[str], picks: int, sig: signal.Signals) -> tuple[int, bool, str]:
    """Run; kill with ``sig`` after ``picks`` picks. (exit code, killed?, output)."""
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    seen, killed, out = 0, False, []
    try:
        for line in proc.stdout:
            out.append(line)
            if line.rstrip().endswith(": picked"):
                seen += 1
                if seen == picks:
                    proc.send_signal(sig)  # during the next pick cycle
                    killed = True
                    break
        rest, _ = proc.communicate(timeout=120)
        out.append(rest or "")
    finally:
        proc.kill()
        proc.wait()
    return proc.returncode, killed, "".join(out)


def killed_job(index: int, rng: random.Random, args, tally: Tally) -> None:
    tmp = Path(tempfile.mkdtemp(prefix=f"soak-killed-{index}-"))
    n = rng.randint(4, 10)
    seed = rng.randint(0, 10**6)
    cfg = sim_config(
        tmp / "jobs.sqlite", parts=n, time_scale=args.time_scale, seed=seed, table="apart"
    )
    save_toml(tmp / "cell.toml", cfg)
    base = [*CLI, "--config", str(tmp / "cell.toml")]
    kills: list[str] = []
    finished = False
    for _ in range(rng.choice((1, 1, 2))):  # sometimes killed again after the restart
        sig = rng.choice(KILLS)
        cmd = base + (["--resume"] if kills else [])
        code, killed, out = run_until_picks(cmd, rng.randint(1, n - 1), sig)
        if kills and "resuming job" in out:
            tally.noticed[f"process killed ({kills[-1]})"] += 1
        if not killed:
            finished = code == 0
            break
        kills.append(sig.name)
        tally.injected[f"process killed ({sig.name})"] += 1
    if not finished:
        final = subprocess.run(
            base + (["--resume"] if kills else []), capture_output=True, text=True, timeout=300
        )
        finished = final.returncode == 0
        if kills and "resuming job" in final.stderr + final.stdout:
            tally.noticed[f"process killed ({kills[-1]})"] += 1
    world = json.loads((tmp / "jobs.sqlite.world.json").read_text())
    in_bins = [p["id"] for items in world["bins"].values() for p in items]
    scene = make_scene(seed, n).parts
    done, lost, duplicated = check_records(tmp / "jobs.sqlite", scene, in_bins)
    if finished and not world["table"] and not lost and not duplicated:
        for name in kills:
            tally.recovered[f"process killed ({name})"] += 1
    record(tally, n, done, lost, duplicated, len(world["table"]), finished)


def record(tally: Tally, n: int, done: int, lost: int, dup: int, left: int, ok: bool) -> None:
    tally.jobs += 1
    tally.parts += n
    tally.done_picks += done
    tally.lost += lost
    tally.duplicated += dup
    tally.left_on_table += left
    tally.unfinished += not ok


def percentile(values: list[float], q: float) -> float:
    ordered = sorted(values) or [0.0]
    return ordered[min(len(ordered) - 1, round(q / 100 * (len(ordered) - 1)))]


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--jobs", type=int, default=8, help="window jobs with injected faults")
    p.add_argument("--killed", type=int, default=6, help="sorter-job processes killed, resumed")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--time-scale", type=float, default=0.03, help="the simulated arm's clock")
    args = p.parse_args(argv)
    rng = random.Random(args.seed)
    app = QApplication.instance() or QApplication(sys.argv[:1])
    t0 = time.monotonic()
    window_tally, killed_tally = Tally(), Tally()
    probe = LagProbe()
    try:
        for i in range(args.jobs):
            window_job(i, rng, args, window_tally, probe)
            print(f"window job {i + 1}/{args.jobs} done", file=sys.stderr, flush=True)
    finally:
        probe.stop()
    for i in range(args.killed):
        killed_job(i, rng, args, killed_tally)
        print(f"killed job {i + 1}/{args.killed} done", file=sys.stderr, flush=True)
    del app
    wall = time.monotonic() - t0
    lag_ms = [1000 * g for g in probe.lags]
    both = (window_tally, killed_tally)
    rows = [
        ("jobs (window, faults injected)", f"{window_tally.jobs}", ""),
        ("jobs (sorter-job processes, killed and resumed)", f"{killed_tally.jobs}", ""),
        ("parts on the tables", f"{sum(t.parts for t in both)}", ""),
        ("picks recorded done", f"{sum(t.done_picks for t in both)}", "= parts"),
    ]
    kinds = sorted(set().union(*(t.injected for t in both)))
    for kind in kinds:
        injected = sum(t.injected[kind] for t in both)
        noticed = sum(t.noticed[kind] for t in both)
        recovered = sum(t.recovered[kind] for t in both)
        value = f"{injected} / {noticed} / {recovered}"
        rows.append((f"fault: {kind} — injected / noticed / recovered", value, ""))
    rows += [
        ("picks lost", f"{sum(t.lost for t in both)}", "0"),
        ("picks duplicated", f"{sum(t.duplicated for t in both)}", "0"),
        ("parts left on a table", f"{sum(t.left_on_table for t in both)}", "0"),
        ("jobs not ending done", f"{sum(t.unfinished for t in both)}", "0"),
        ("worst window stall (ms; GUI event-loop lag max)", f"{max(lag_ms or [0]):.1f}", ""),
        (
            "window event-loop lag p50 / p99 (ms)",
            f"{percentile(lag_ms, 50):.1f} / {percentile(lag_ms, 99):.1f}",
            "p99 <= 50",
        ),
        ("wall time (s)", f"{wall:.0f}", ""),
    ]
    print(
        f"Soak: {args.jobs} window jobs + {args.killed} killed jobs, seed {args.seed}, arm time "
        f"scale {args.time_scale:g}, {os.cpu_count()} CPUs, load average "
        f"{os.getloadavg()[0]:.1f}\n"
    )
    print("| measure | value | target |\n|---|---|---|")
    for name, value, target in rows:
        print(f"| {name} | {value} | {target} |")
    bad = sum(t.lost + t.duplicated + t.left_on_table + t.unfinished for t in both)
    return 0 if bad == 0 else 1


if __name__ == "__main__":
    raise SystemExit(main())
