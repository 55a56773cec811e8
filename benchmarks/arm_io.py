"""DOBOT link benchmark against the emulator over a real pty (the client's own code path).

    python benchmarks/arm_io.py [--requests 500] [--trials 40] [--cycles 6] [--only horizon]

Measures the round-trip latency per request kind, how many requests and wait-loop polls per
second the link sustains, and the emergency-stop latency (call -> force-stop frame written, and
-> frame parsed by the emulator) while another thread is in the middle of a request, in two
cases: a reader hammering the port, and a request stuck waiting for a reply that never comes.
Target: e-stop under 50 ms. Runs on a bare pty, then with the emulator adding the wire time of
115200 baud to each exchange (what a real arm's USB-serial link costs at least). Then the cost of
the short queued horizon: pick-and-place cycles at the emulator's real timing (time scale 1, 115200
baud), one motion queued at a time (the default) against the whole cycle queued at once, cycle by
cycle in turn, with what each would leave the arm running if the process died at the worst moment.
Prints markdown tables.
"""

from __future__ import annotations

import argparse
import contextlib
import logging
import statistics
import sys
import threading
import time
from collections.abc import Callable, Sequence

from sorter_gui.domain.arm import ArmError, MoveMode, PickParams, Pose
from sorter_gui.hardware.dobot import DobotEmulator, DobotMagician
from sorter_gui.hardware.dobot import protocol as p
from sorter_gui.hardware.dobot.motion import MotionParams, motion_time_s

TIME_SCALE = 0.05
ESTOP_TARGET_MS = 50.0


def percentile(values: Sequence[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, round(q * (len(ordered) - 1)))]


def row(name: str, samples_ms: Sequence[float], extra: str = "") -> str:
    return (
        f"| {name} | {len(samples_ms)} | {statistics.median(samples_ms):.3f} | "
        f"{percentile(samples_ms, 0.95):.3f} | {max(samples_ms):.3f} |{extra}"
    )


def round_trips(arm: DobotMagician, count: int) -> list[str]:
    link = arm.link
    kinds: list[tuple[str, Callable[[], p.Frame]]] = [
        ("GetPose", lambda: p.get(p.Cmd.POSE)),
        ("GetQueuedCmdCurrentIndex", lambda: p.get(p.Cmd.QUEUE_CURRENT_INDEX)),
        ("GetAlarmsState", lambda: p.get(p.Cmd.ALARMS)),
        ("SetPTPCommonParams (immediate)", lambda: p.ptp_common_params(100, 100)),
        ("SetWAITCmd 0 ms (queued)", lambda: p.wait_ms(0)),
    ]
    lines = [
        "| request | n | median ms | p95 ms | max ms |",
        "|---|---|---|---|---|",
    ]
    for name, make in kinds:
        samples = []
        for _ in range(count):
            frame = make()
            started = time.perf_counter()
            link.request(frame)
            samples.append((time.perf_counter() - started) * 1000)
        lines.append(row(name, samples))
    return lines


def throughput(arm: DobotMagician, emu: DobotEmulator, seconds: float) -> list[str]:
    link = arm.link
    frame = p.get(p.Cmd.QUEUE_CURRENT_INDEX)
    done = 0
    deadline = time.perf_counter() + seconds
    while time.perf_counter() < deadline:
        link.request(frame)
        done += 1
    reads_per_s = done / seconds
    # a real wait: one slow move, counting the index polls the emulator receives meanwhile
    arm.move_to(Pose(200.0, 0.0, 0.0, 0.0), MoveMode.MOVL)
    arm.set_speed(5.0)  # 100 mm: 20 s of arm time, 1 s here
    before = sum(f.cmd == p.Cmd.QUEUE_CURRENT_INDEX for f in emu.received)
    started = time.perf_counter()
    arm.move_to(Pose(300.0, 0.0, 0.0, 0.0), MoveMode.MOVL)
    waited = time.perf_counter() - started
    polls = sum(f.cmd == p.Cmd.QUEUE_CURRENT_INDEX for f in emu.received) - before
    arm.set_speed(200.0)
    return [
        "| measure | value |",
        "|---|---|",
        f"| back-to-back GetQueuedCmdCurrentIndex | {reads_per_s:.0f} requests/s |",
        f"| wait-loop polls (index + alarms, {arm.poll_interval_s * 1000:g} ms pause) during a "
        f"{waited:.2f} s move | {polls / waited:.0f} polls/s |",
    ]


def estop_trial(
    arm: DobotMagician, emu: DobotEmulator, blocked: bool
) -> tuple[float, float, float]:
    """One e-stop during a long move while another thread is mid-request.
    Returns (call->written, call->parsed by the arm, whole call) in ms."""
    arm.move_to(Pose(200.0, 0.0, 0.0, 0.0), MoveMode.MOVL)
    arm.set_speed(10.0)
    index = arm.queue_move(Pose(300.0, 0.0, 0.0, 0.0), MoveMode.MOVL)
    stop_readers = threading.Event()

    def mover() -> None:
        with contextlib.suppress(ArmError):  # ArmStopped: the point of the exercise
            arm.wait_for_index(index)

    def reader() -> None:
        while not stop_readers.is_set():
            with contextlib.suppress(ArmError):
                arm.pose()

    def stuck() -> None:
        with contextlib.suppress(ArmError):
            arm.link.request(p.get(p.Cmd.POSE))

    threads = [threading.Thread(target=mover)]
    if blocked:
        emu.drop_next_reply(p.Cmd.POSE, count=1)
        threads.append(threading.Thread(target=stuck))
    else:
        threads.append(threading.Thread(target=reader))
    for t in threads:
        t.start()
    deadline = time.monotonic() + 2.0
    while emu.pose.x < 205.0 and time.monotonic() < deadline:
        time.sleep(0.001)
    if blocked:
        while emu.replies_dropped == 0 and time.monotonic() < deadline:
            time.sleep(0.001)
        time.sleep(0.005)  # well inside its 0.3 s timeout
    sent_before = len(emu.received)
    called = time.monotonic()
    arm.emergency_stop()
    whole = time.monotonic() - called
    stop_readers.set()
    for t in threads:
        t.join(timeout=5.0)
    parsed = next(
        t
        for f, t in zip(emu.received[sent_before:], emu.received_at[sent_before:], strict=True)
        if f.key == (p.Cmd.QUEUE_FORCE_STOP, p.Ctrl.SET)
    )
    assert arm.last_estop_write_s is not None
    arm.set_speed(200.0)
    return arm.last_estop_write_s * 1000, (parsed - called) * 1000, whole * 1000


def estop(arm: DobotMagician, emu: DobotEmulator, trials: int) -> list[str]:
    lines = [
        "| e-stop while another thread ... | n | median ms | p95 ms | max ms | target |",
        "|---|---|---|---|---|---|",
    ]
    for blocked, label in ((False, "reads back-to-back"), (True, "waits on a lost reply")):
        results = [estop_trial(arm, emu, blocked) for _ in range(trials)]
        written = [r[0] for r in results]
        ok = " met |" if max(written) < ESTOP_TARGET_MS else " MISSED |"
        lines.append(row(f"{label}: call → force-stop written", written, ok))
        lines.append(row(f"{label}: call → parsed by the arm", [r[1] for r in results], " |"))
        lines.append(row(f"{label}: whole call (acks awaited)", [r[2] for r in results], " |"))
    return lines


PICKS = [
    Pose(250.0, 60.0, -50.0, 30.0),
    Pose(220.0, -40.0, -50.0, -20.0),
    Pose(285.0, 15.0, -50.0, 70.0),
    Pose(205.0, 95.0, -50.0, 10.0),
    Pose(240.0, -85.0, -50.0, 45.0),
]
BINS = [Pose(150.0, 160.0, -20.0), Pose(190.0, -165.0, -20.0), Pose(225.0, 165.0, -20.0)]
CYCLE = PickParams(grip_z_mm=-50.0, approach_z_mm=-20.0, drop_z_mm=-20.0, dwell_s=0.3)


def cycle_model_s(arm: DobotMagician, start: Pose, pick: Pose, drop: Pose) -> tuple[float, Pose]:
    """The arm's own time for one cycle (motions from the motion model + the dwells), and
    where it ends."""
    above, grasp, release = arm.pick_targets(start, pick, drop, CYCLE)
    m = MotionParams()
    legs = [
        (start, above, MoveMode.JUMP),
        (above, grasp, MoveMode.MOVL),
        (grasp, above, MoveMode.MOVL),
        (above, release, MoveMode.JUMP),
    ]
    return sum(motion_time_s(a, b, mode, m) for a, b, mode in legs) + 3 * CYCLE.dwell_s, release


def horizon(cycles: int) -> list[str]:
    """Cycle times, one motion queued at a time vs the whole cycle, alternating cycle by cycle
    so machine load falls on both alike."""
    setups = {}
    with contextlib.ExitStack() as stack:
        for label, motion_horizon in (("one motion at a time (default)", 1), ("whole cycle", None)):
            emu = stack.enter_context(DobotEmulator(time_scale=1.0, baudrate=p.BAUDRATE))
            arm = stack.enter_context(DobotMagician(emu.port, motion_horizon=motion_horizon))
            setups[label] = (emu, arm, [], [])
        for i in range(cycles):
            pick, drop = PICKS[i % len(PICKS)], BINS[i % len(BINS)]
            for _emu, arm, walls, models in setups.values():
                model, _ = cycle_model_s(arm, arm.pose(), pick, drop)
                started = time.perf_counter()
                arm.pick_and_place(pick, drop, CYCLE)
                walls.append(time.perf_counter() - started)
                models.append(model)
        lines = [
            "| queued horizon | cycles | median cycle s | mean cycle s | arm's own time s | "
            "overhead | most motions queued | most commands queued |",
            "|---|---|---|---|---|---|---|---|",
        ]
        means = {}
        for label, (emu, _arm, walls, models) in setups.items():
            mean, model = statistics.mean(walls), statistics.mean(models)
            means[label] = mean
            lines.append(
                f"| {label} | {len(walls)} | {statistics.median(walls):.3f} | {mean:.3f} | "
                f"{model:.3f} | {100 * (mean - model) / model:+.1f} % | "
                f"{emu.max_motions_pending} | {emu.max_queue_length} |"
            )
        short, whole = means.values()
        lines.append("")
        lines.append(
            f"Short horizon costs {1000 * (short - whole) / 4:.1f} ms per motion, "
            f"{100 * (short - whole) / whole:+.2f} % per cycle."
        )
    return lines


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--requests", type=int, default=500, help="round trips per kind")
    parser.add_argument("--trials", type=int, default=40, help="e-stop trials per case")
    parser.add_argument("--seconds", type=float, default=2.0, help="throughput run length")
    parser.add_argument("--cycles", type=int, default=6, help="pick cycles per horizon")
    parser.add_argument("--only", choices=["link", "horizon"], default=None)
    args = parser.parse_args(argv)
    logging.disable(logging.WARNING)  # the e-stop warnings would interleave with the tables
    print(f"DOBOT client against the emulator over a pty, Python {sys.version.split()[0]}")
    if args.only != "horizon":
        link_tables(args)
    if args.only != "link":
        print()
        print("### queued horizon: pick cycles at real timing, 115200 baud")
        print()
        print("\n".join(horizon(args.cycles)))
    return 0


def link_tables(args: argparse.Namespace) -> None:
    for baud, title in (
        (None, "bare pty (client + pty cost only)"),
        (p.BAUDRATE, "pty + wire time at 115200 baud 8N1"),
    ):
        with (
            DobotEmulator(time_scale=TIME_SCALE, baudrate=baud) as emu,
            DobotMagician(emu.port, time_scale=TIME_SCALE) as arm,
        ):
            print()
            print(f"### {title}")
            print()
            print(
                "\n".join(round_trips(arm, args.requests if baud is None else args.requests // 5))
            )
            print()
            print("\n".join(throughput(arm, emu, args.seconds)))
            print()
            print("\n".join(estop(arm, emu, args.trials)))


if __name__ == "__main__":
    sys.exit(main())
