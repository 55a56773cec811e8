"""The operator window during a simulated job; prints a markdown table.

    .venv/bin/python benchmarks/gui.py [--parts 10] [--time-scale 1.0] [--fps 17]
        [--detector diffddet] [--opcua-clients 20] [--table hostile|apart]

The real window (offscreen) on the real simulated cell: 2448x2050 camera frames at 17 fps, live
detection on, a whole sorting job started from the Start button. The table is the simulated
cell's default, the hostile one (touching parts, heaps, strangers, drifting light, jaws that take
room); ``--table apart`` measures the kind table of earlier rounds' figures. Measured:

- frames shown per second by the live view, against frames delivered by the camera;
- live detections shown per second: results of the live detector (the classical one, or with
  ``--detector diffddet`` the shipped DiffDDet, on ONNX Runtime when its export and
  onnxruntime are there) that the window received and handed to its overlay, and the
  detector's own p50 seconds per frame;
- event-loop lag: how late a zero-timer posted every 2 ms runs (p50 / p99 / max, uniform
  in time);
- the paper's GA and the NN-seeded GA that the window runs on the job's parts in the planner
  thread while the job picks (generations streamed, seconds from the plan to their end);
- job wall time against the arm's own motion time (the durations the simulated arm's motion
  model prescribes for every move, dwell and gripper action): the difference is software
  overhead (capture, detection, planning, verification, hand-overs between threads).

With ``--opcua-clients N`` the window also serves its cell over OPC UA as ``sorter-gui --opcua``
does (``app_opcua.serve_window``; a free localhost port, the unsigned endpoint and a users file
of this run's own), and N asyncua clients in a process of their own
(``benchmarks/opcua_clients.py``) subscribe to the job's counts, state and current pick during
the whole job: the same figures, with the data-change notifications they received.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")

from PySide6.QtCore import QEventLoop, Qt, QTimer
from PySide6.QtWidgets import QApplication

from sorter_gui.cell.backends import build_cell
from sorter_gui.cell.services import make_services
from sorter_gui.domain.arm import GripperState, MoveMode, Pose
from sorter_gui.sim import SimArm
from sorter_gui.sim.cell_config import job_budget_s, sim_config
from sorter_gui.widgets.main_window import MainWindow

SLOT_S = 0.002


class TimedSimArm(SimArm):
    """The simulated arm, adding up the time its own motion model prescribes."""

    own_seconds = 0.0

    def move_to(self, target: Pose, mode: MoveMode = MoveMode.JUMP) -> None:
        self.own_seconds += self.motion_time(self.world.tool_pose, target, mode)
        super().move_to(target, mode)

    def dwell(self, seconds: float) -> None:
        self.own_seconds += seconds * self.time_scale
        super().dwell(seconds)

    def set_gripper(self, state: GripperState) -> None:
        if GripperState(state) != GripperState.OFF:
            self.own_seconds += self.gripper_time_s * self.time_scale
        super().set_gripper(state)


def percentile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, round(q / 100 * (len(ordered) - 1)))]


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--parts", type=int, default=10)
    p.add_argument("--time-scale", type=float, default=1.0)
    p.add_argument("--fps", type=float, default=17.0)
    p.add_argument("--width", type=int, default=2448)
    p.add_argument("--height", type=int, default=2050)
    p.add_argument(
        "--detector",
        choices=("classic", "diffddet"),
        default="classic",
        help="the live and the job's detector (diffddet: the shipped model)",
    )
    p.add_argument(
        "--table",
        choices=("hostile", "apart"),
        default=None,
        help="[sim] table (default: the simulated cell's, the hostile one)",
    )
    p.add_argument(
        "--switch-interval",
        type=float,
        default=None,
        help="set the interpreter's thread switch interval (s; Python's default 0.005)",
    )
    p.add_argument(
        "--opcua-clients",
        type=int,
        default=0,
        help="serve the cell over OPC UA with N subscribed clients during the job (0: no server)",
    )
    p.add_argument(
        "--opcua-interval-ms",
        type=float,
        default=10.0,
        help="the clients' publishing interval (ms)",
    )
    args = p.parse_args(argv)
    if args.opcua_clients < 0:
        p.error(f"--opcua-clients {args.opcua_clients}: expected 0 or more")
    if args.switch_interval is not None:
        sys.setswitchinterval(args.switch_interval)

    app = QApplication.instance() or QApplication(sys.argv[:1])
    tmp = Path(tempfile.mkdtemp(prefix="gui-bench-"))
    config = sim_config(
        tmp / "jobs.sqlite",
        parts=args.parts,
        time_scale=args.time_scale,
        fps=args.fps,
        width=args.width,
        height=args.height,
        table=args.table,
    )
    config = config.model_copy(
        update={"detector": config.detector.model_copy(update={"kind": args.detector})}
    )
    if args.opcua_clients:
        # deferred: asyncua only for a served cell, as sorter-gui --opcua does
        from opcua_clients import Clients, with_opcua  # benchmarks/opcua_clients.py

        config = with_opcua(config, tmp)
    parts = build_cell(config)
    parts.arm = TimedSimArm(
        parts.world, speed_mm_s=config.arm.speed_mm_s, time_scale=config.arm.time_scale
    )
    render_s: list[float] = []
    real_render = parts.camera.render

    def timed_render(*a, **k):
        t = time.perf_counter()
        image = real_render(*a, **k)
        render_s.append(time.perf_counter() - t)
        return image

    parts.camera.render = timed_render  # what the grab thread spends drawing the simulated table

    services = make_services(parts, None)
    window = MainWindow(services)
    window.resize(1500, 950)
    window.show()
    services.start()
    server = clients = None

    # Lag probe: every SLOT_S a zero-timer is posted; its lag is how long after the slot it
    # ran. When the loop was blocked, every slot that passed meanwhile counts with the wait an
    # event posted then would have had, so the samples are uniform in time. (A zero-timer left
    # repeating back to back would keep the GUI thread busy itself: ~250,000 firings a second
    # here, starving the other threads of the interpreter lock.)
    lags: list[float] = []
    measuring = [False]
    due = [time.perf_counter()]

    def probe_fired(posted: float) -> None:
        now = time.perf_counter()
        if measuring[0]:
            slot = posted
            while slot <= now:
                lags.append(now - slot)
                slot += SLOT_S
        due[0] = max(due[0], now)

    def post_probe() -> None:
        slot = due[0]
        due[0] = slot + SLOT_S
        QTimer.singleShot(0, lambda: probe_fired(slot))

    probe = QTimer()
    probe.setTimerType(Qt.TimerType.PreciseTimer)
    probe.setInterval(round(SLOT_S * 1000))
    probe.timeout.connect(post_probe)
    probe.start()

    def spin_until(condition, timeout_s: float) -> bool:
        """Run Qt's own event loop (so the zero-timer measures it) until ``condition()``."""
        loop = QEventLoop()
        check = QTimer()
        check.timeout.connect(lambda: condition() and loop.quit())
        check.start(20)
        QTimer.singleShot(int(timeout_s * 1000), loop.quit)
        loop.exec()
        check.stop()
        return bool(condition())

    try:
        if args.opcua_clients:
            from sorter_gui.app_opcua import serve_window  # deferred: as sorter-gui --opcua

            server = serve_window(window, services)
            budget = job_budget_s(parts.arm, config, args.parts, slack_s=180)
            clients = Clients(config.opcua.endpoint, args, seconds=budget)
            if not spin_until(lambda: clients.ready or clients.gone, 120):
                print(f"{args.opcua_clients} OPC UA clients did not subscribe", file=sys.stderr)
                return 1
            if clients.gone:
                print("the OPC UA clients' process ended before they subscribed", file=sys.stderr)
                return 1
        if not spin_until(lambda: window.view.frames_shown > 5, 30):
            print("the live view showed no frames", file=sys.stderr)
            return 1
        received = [0]
        services.camera.preview_ready.connect(lambda _p: received.__setitem__(0, received[0] + 1))
        done: list[dict] = []
        services.job.finished.connect(done.append)
        # the window runs the paper's GA and the NN-seeded GA on the job's parts in the planner
        # thread while the job picks: count their generations and time them
        ga = {"generations": 0, "started": None, "ended": None}
        services.job.planned.connect(
            lambda _p: ga["started"] is None and ga.__setitem__("started", time.monotonic())
        )
        services.planner.generation.connect(
            lambda *_a: ga.__setitem__("generations", ga["generations"] + 1)
        )
        services.planner.all_done.connect(lambda _r: ga.__setitem__("ended", time.monotonic()))
        shown0, camera0 = window.view.frames_shown, services.camera._worker.meter
        detections0 = window.view.live_detections_shown
        latencies: list[float] = []
        services.detector.result_ready.connect(lambda r: latencies.append(r.latency_s))
        grabbed0 = _grabbed(services)
        t0 = time.monotonic()
        measuring[0] = True
        due[0] = time.perf_counter()
        if clients is not None:
            clients.send("count")  # from now on: the initial values are not counted
            if not spin_until(lambda: clients.counting or clients.gone, 30):
                print("the OPC UA clients did not start counting", file=sys.stderr)
                return 1
        window.job_panel.start_button.click()
        budget = job_budget_s(parts.arm, config, args.parts, slack_s=60)
        if not spin_until(lambda: bool(done), budget):
            print(f"the job did not finish within {budget:.0f} s", file=sys.stderr)
            return 1
        wall = time.monotonic() - t0
        measuring[0] = False
        del camera0
        shown = window.view.frames_shown - shown0
        detections_shown = window.view.live_detections_shown - detections0
        delivered = received[0]
        grabbed = _grabbed(services) - grabbed0
        summary = done[0]
        if clients is not None:
            spin_until(lambda: False, 0.5)  # the last notifications' publishing interval
            clients.send("stop")
            if not spin_until(lambda: clients.result is not None or clients.gone, 60):
                print("the OPC UA clients did not report", file=sys.stderr)
                return 1
    finally:
        probe.stop()
        if clients is not None:
            clients.close()
        if server is not None:
            server.stop()
            window.remote_toggle.disconnect_feed()
        window.close()
        services.shutdown()
        window.deleteLater()
        app.processEvents()

    own = parts.arm.own_seconds
    overhead = wall - own
    lag_ms = [1000 * g for g in lags]
    rows: list[tuple[str, str, str]] = []
    if clients is not None:
        got = clients.result or {}
        per = got.get("per_client") or [0]
        rows += [
            (
                "OPC UA clients subscribed (separate process; publishing interval ms)",
                f"{got.get('clients', 0)} ({args.opcua_interval_ms:g})",
                "",
            ),
            (
                "data-change notifications received during the job (all / per client min-max)",
                f"{got.get('notifications', 0)} / {min(per)}-{max(per)}",
                "",
            ),
        ]
    rows += [
        ("camera frames", f"{args.width}x{args.height} at {args.fps:g} fps", ""),
        ("frames produced by the camera clock / s", f"{grabbed / wall:.1f}", ""),
        ("frames grabbed and delivered to the window / s", f"{delivered / wall:.1f}", ""),
        ("frames shown / s", f"{shown / wall:.1f}", f"all ({args.fps:g})"),
        ("frames shown / delivered / produced", f"{shown} / {delivered} / {grabbed}", ""),
        (
            f"live detections shown / s ({services.detector.detector.name}"
            f"{_runtime(services.detector.detector)})",
            f"{detections_shown / wall:.1f}",
            ">= 15",
        ),
        (
            "live detection p50 / p90 (ms per frame, in the detector thread)",
            f"{1000 * percentile(latencies, 50):.0f} / {1000 * percentile(latencies, 90):.0f}"
            if latencies
            else "n/a",
            "",
        ),
        (
            "simulated-frame render in the camera thread p50 / p90 (ms)",
            f"{1000 * percentile(render_s, 50):.0f} / {1000 * percentile(render_s, 90):.0f}",
            "",
        ),
        (
            f"event-loop lag p50 / p99 (ms; zero-timer every {1000 * SLOT_S:g} ms)",
            f"{percentile(lag_ms, 50):.1f} / {percentile(lag_ms, 99):.1f}",
            "p99 <= 50",
        ),
        ("event-loop lag max (ms)", f"{max(lag_ms):.1f}", ""),
        (
            "job",
            f"{summary['state']}, {summary['parts_found']} found, {summary['parts_left']} left",
            "",
        ),
        ("job wall time (s)", f"{wall:.2f}", ""),
        ("arm's own motion time (s)", f"{own:.2f}", ""),
        ("software overhead (s)", f"{overhead:.2f}", ""),
        ("software overhead (% of job)", f"{100 * overhead / wall:.1f}", "<= 5"),
    ]
    if ga["started"] is not None and ga["ended"] is not None:
        rows.append(
            (
                "GA runs beside the job (planner thread): generations / seconds",
                f"{ga['generations']} / {ga['ended'] - ga['started']:.2f}",
                "",
            )
        )
    phases = summary["phase_seconds"]
    rows.append(("phases (s)", ", ".join(f"{k} {v:.2f}" for k, v in phases.items()), ""))
    print(
        f"GUI during a simulated job ({args.parts} parts, {config.sim.table} table,"
        f" arm time scale {args.time_scale:g},"
        f" {os.cpu_count()} CPUs, thread switch interval {sys.getswitchinterval() * 1000:g} ms,"
        f" load average {os.getloadavg()[0]:.1f})\n"
    )
    print("| measure | value | target |")
    print("|---|---|---|")
    for name, value, target in rows:
        print(f"| {name} | {value} | {target} |")
    return 0


def _runtime(detector) -> str:
    runtime = getattr(detector, "runtime", None)
    return f" on {runtime}" if runtime else ""


def _grabbed(services) -> int:
    return services.camera.latest.latest().frame_id + 1


if __name__ == "__main__":
    raise SystemExit(main())
