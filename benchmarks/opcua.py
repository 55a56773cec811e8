"""OPC UA server benchmark on the simulated cell, headless (the real server, real asyncua
clients on localhost, each in its own thread and event loop).

    python benchmarks/opcua.py [--parts 12] [--jobs 3] [--clients 20] [--calls 200]

1. Latency from a job event (the job's ``counts_changed`` / ``state_changed``, in the job's
   thread) to a subscribed client's data-change notification (publishing interval 10 ms), p50 /
   p99; target p99 <= 100 ms. With one client, then with ``--clients`` clients subscribed.
2. The job's own time with no server, and with the server and ``--clients`` clients subscribed
   (target: <= 5 % more), and the lag of a 10 ms ticker thread meanwhile (a stand-in for the
   window's event loop: target p99 <= 50 ms).
3. Method call round trip (Stop with no job: the access check, the cell, the answer) and a read.
Prints markdown tables; the figures depend on the machine's load (printed). The jobs run on the
kind table (``[sim] table = "apart"``, not the simulated cell's hostile default), so the job's
time with and without the server, and against earlier rounds' figures, is the same work.
"""

from __future__ import annotations

import argparse
import asyncio
import logging
import os
import socket
import statistics
import tempfile
import threading
import time
from pathlib import Path

from asyncua import Client, ua

from sorter_gui.cell.backends import build_cell
from sorter_gui.cell.opcua_server import OpcuaServer
from sorter_gui.cell.opcua_space import NAMESPACE
from sorter_gui.cell.opcua_users import UsersFile
from sorter_gui.cell.remote import Caller, ControlMode, RemoteRole, StartOptions
from sorter_gui.cell.remote_headless import HeadlessCell
from sorter_gui.config import OpcuaConfig
from sorter_gui.sim.cell_config import sim_config

OPERATOR = Caller("bench", RemoteRole.OPERATOR)
PASSWORD = "bench-password"
LATENCY_TARGET_MS, LAG_TARGET_MS, OVERHEAD_TARGET = 100.0, 50.0, 0.05


def pct(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return (
        ordered[min(len(ordered) - 1, round(q * (len(ordered) - 1)))] if ordered else float("nan")
    )


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class EventClock:
    """When each job event happened (the job's thread), keyed as the client will see it."""

    def __init__(self) -> None:
        self.at: dict[tuple[str, object], list[float]] = {}

    def job_started(self, job) -> None:
        job.events.counts_changed.connect(self.counts)
        job.events.state_changed.connect(self.state)

    def counts(self, counts) -> None:
        self.at.setdefault(("Job/PartsDone", counts.done), []).append(time.monotonic())

    def state(self, state, reason) -> None:
        self.at.setdefault(("Job/JobState", str(state)), []).append(time.monotonic())


class Subscriber:
    """One client in its own thread: subscribes and notes when each value arrived."""

    def __init__(self, url: str) -> None:
        self.url = url
        self.seen: list[tuple[str, object, float]] = []
        self.ready = threading.Event()
        self._stop: asyncio.Event | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self.thread = threading.Thread(target=lambda: asyncio.run(self._main()), daemon=True)

    def datachange_notification(self, node, val, data) -> None:
        self.seen.append((self._paths[node.nodeid], val, time.monotonic()))

    async def _main(self) -> None:
        self._loop, self._stop = asyncio.get_running_loop(), asyncio.Event()
        client = Client(self.url, timeout=30)
        client.set_user("bench")
        client.set_password(PASSWORD)
        async with client:
            ns = await client.get_namespace_index(NAMESPACE)
            paths = ["Job/PartsDone", "Job/JobState"]
            nodes = [client.get_node(ua.NodeId(f"Cell/{p}", ns)) for p in paths]
            self._paths = {n.nodeid: p for n, p in zip(nodes, paths, strict=True)}
            sub = await client.create_subscription(10, self)
            await sub.subscribe_data_change(nodes)
            self.ready.set()
            await self._stop.wait()

    def start(self) -> Subscriber:
        self.thread.start()
        if not self.ready.wait(60):
            raise RuntimeError("a client did not subscribe within 60 s")
        return self

    def stop(self) -> None:
        assert self._loop is not None and self._stop is not None
        self._loop.call_soon_threadsafe(self._stop.set)
        self.thread.join(30)


class Ticker:
    """A thread that wants to run every 10 ms: how late it runs (GIL and load)."""

    def __init__(self) -> None:
        self.lags: list[float] = []
        self._stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        while not self._stop.is_set():
            t = time.monotonic()
            time.sleep(0.01)
            self.lags.append((time.monotonic() - t - 0.01) * 1000)

    def __enter__(self) -> Ticker:
        self.thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self.thread.join()


def run_jobs(cell: HeadlessCell, jobs: int) -> list[float]:
    seconds = []
    for _ in range(jobs):  # (one per fresh cell here: a finished job leaves the table clear)
        t = time.monotonic()
        cell.start(StartOptions(), OPERATOR)
        cell.wait()
        seconds.append(time.monotonic() - t)
        if cell.summary is None or cell.summary["state"] != "done":
            raise RuntimeError(f"a job did not finish: {cell.summary}")
    return seconds


def latencies(clock: EventClock, subs: list[Subscriber]) -> list[float]:
    out = []
    for sub in subs:
        for path, value, t in sub.seen:
            # the latest event that set this value before it arrived (a state comes back:
            # capturing, then capturing again to verify)
            before = [t0 for t0 in clock.at.get((path, value), ()) if t0 <= t]
            if before:
                out.append((t - max(before)) * 1000)
    return out


def new_cell(folder: Path, parts: int, seed: int) -> HeadlessCell:
    config = sim_config(
        folder / f"jobs{seed}.sqlite", parts=parts, time_scale=0.02, seed=seed, table="apart"
    )
    cell = HeadlessCell(build_cell(config), None, mode=ControlMode.REMOTE)
    cell.open()
    return cell


def phase(folder: Path, users: UsersFile, args, clients: int, seed: int):
    cell = new_cell(folder, args.parts, seed)
    clock = EventClock()
    cell.tracker.feed.job_started.connect(clock.job_started)
    config = OpcuaConfig(
        enabled=True, endpoint=f"opc.tcp://127.0.0.1:{free_port()}/sorter", security=["None"]
    )
    server = OpcuaServer(config, cell, users)
    server.start()
    subs = [Subscriber(config.endpoint).start() for _ in range(clients)]
    try:
        with Ticker() as ticker:
            seconds = run_jobs(cell, 1)
        time.sleep(0.3)  # the last notifications' publishing interval
    finally:
        for sub in subs:
            sub.stop()
        server.stop()
        cell.close()
    return seconds, latencies(clock, subs), ticker.lags


def baseline(folder: Path, args, seed: int):
    cell = new_cell(folder, args.parts, seed)
    try:
        with Ticker() as ticker:
            seconds = run_jobs(cell, 1)
    finally:
        cell.close()
    return seconds, ticker.lags


async def round_trips(url: str, calls: int) -> tuple[list[float], list[float]]:
    client = Client(url, timeout=30)
    client.set_user("bench")
    client.set_password(PASSWORD)
    async with client:
        ns = await client.get_namespace_index(NAMESPACE)
        request = ua.CallMethodRequest()
        request.ObjectId, request.MethodId = ua.NodeId("Cell", ns), ua.NodeId("Cell/Stop", ns)
        node = client.get_node(ua.NodeId("Cell/State/CurrentState", ns))
        call_ms, read_ms = [], []
        for _ in range(calls):
            t = time.monotonic()
            (res,) = await client.uaclient.call([request])
            call_ms.append((time.monotonic() - t) * 1000)
            assert res.StatusCode.is_good()
            t = time.monotonic()
            await node.read_value()
            read_ms.append((time.monotonic() - t) * 1000)
    return call_ms, read_ms


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--parts", type=int, default=12)
    p.add_argument("--jobs", type=int, default=3, help="jobs per case (each a fresh table)")
    p.add_argument("--clients", type=int, default=20)
    p.add_argument("--calls", type=int, default=200)
    args = p.parse_args(argv)
    logging.basicConfig(level=logging.ERROR)
    load = os.getloadavg()
    print(f"load average {load[0]:.2f} {load[1]:.2f}; {os.cpu_count()} cores")
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        users = UsersFile(folder / "users.json")
        users.add("bench", RemoteRole.OPERATOR, PASSWORD)
        cases: dict[str, dict[str, list[float]]] = {}
        for name, clients in (
            ("no server", None),
            ("server, 1 client", 1),
            (f"server, {args.clients} clients", args.clients),
        ):
            case = cases.setdefault(name, {"seconds": [], "latency": [], "lag": []})
            for j in range(args.jobs):
                seed = 100 + j  # the same tables in every case
                if clients is None:
                    seconds, lag = baseline(folder, args, seed)
                    lat: list[float] = []
                else:
                    seconds, lat, lag = phase(folder, users, args, clients, seed)
                case["seconds"] += seconds
                case["latency"] += lat
                case["lag"] += lag
        base = statistics.mean(cases["no server"]["seconds"])
        print(f"\n{args.jobs} job(s) of {args.parts} parts per case, time scale 0.02, ", end="")
        print("publishing interval 10 ms\n")
        print("| case | job s (mean) | overhead | event→notification n | p50 ms | p99 ms |", end="")
        print(" ticker lag p99 ms |")
        print("|---|---|---|---|---|---|---|")
        for name, c in cases.items():
            mean = statistics.mean(c["seconds"])
            lat = c["latency"]
            print(
                f"| {name} | {mean:.2f} | {100 * (mean / base - 1):+.1f} % | {len(lat)} | "
                f"{pct(lat, 0.5):.1f} | {pct(lat, 0.99):.1f} | {pct(c['lag'], 0.99):.1f} |"
            )
        print(
            f"\ntargets: p99 <= {LATENCY_TARGET_MS:.0f} ms, overhead <= "
            f"{100 * OVERHEAD_TARGET:.0f} %, lag p99 <= {LAG_TARGET_MS:.0f} ms"
        )
        cell = new_cell(folder, 0, 1)
        config = OpcuaConfig(
            enabled=True, endpoint=f"opc.tcp://127.0.0.1:{free_port()}/sorter", security=["None"]
        )
        server = OpcuaServer(config, cell, users)
        server.start()
        try:
            call_ms, read_ms = asyncio.run(round_trips(config.endpoint, args.calls))
        finally:
            server.stop()
            cell.close()
        print("\n| round trip | n | p50 ms | p99 ms |\n|---|---|---|---|")
        for name, ms in (
            ("method call (Stop, no job)", call_ms),
            ("read (State/CurrentState)", read_ms),
        ):
            print(f"| {name} | {len(ms)} | {pct(ms, 0.5):.2f} | {pct(ms, 0.99):.2f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
