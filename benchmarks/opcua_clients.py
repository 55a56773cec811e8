"""OPC UA clients for ``benchmarks/gui.py --opcua-clients N``: a process of its own (its own
interpreter and asyncio loop, so the clients take nothing from the window's process), N asyncua
clients on localhost, each subscribed to the job's counts, state and current pick.

    python benchmarks/opcua_clients.py opc.tcp://127.0.0.1:PORT/sorter N [--interval-ms 10]
        [--seconds 600]

Prints ``ready`` once every client is subscribed. Reads commands from stdin: ``count`` sets the
notification counters to zero (the initial values each subscription gets are not counted) and
answers ``counting``,
``stop`` (or the end of stdin) disconnects the clients and prints one JSON line
``{"clients": N, "notifications": n, "per_client": [...]}``. Stops by itself after
``--seconds`` in any case. :class:`Clients` is the window benchmark's handle on that process.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
import logging
import socket
import subprocess
import sys
import threading
from pathlib import Path

from asyncua import Client, ua

from sorter_gui.cell.opcua_space import NAMESPACE
from sorter_gui.config import OpcuaConfig

PATHS = (
    "Job/JobState",
    "Job/PartsFound",
    "Job/PartsDone",
    "Job/PartsFailed",
    "Job/PartsLeft",
    "Job/CurrentPick/TaskId",
    "Job/CurrentPick/Part",
    "Job/CurrentPick/X",
    "Job/CurrentPick/Y",
    "Job/CurrentPick/R",
    "Job/CurrentPick/Status",
)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def with_opcua(config, folder: Path):
    """The config with its OPC UA server on: a free localhost port, the unsigned endpoint (this
    run's own throwaway config only) and anonymous read; users and certificates in ``folder``."""
    opcua = OpcuaConfig(
        enabled=True,
        endpoint=f"opc.tcp://127.0.0.1:{free_port()}/sorter",
        security=["None"],
        anonymous="read",
        users=folder / "opcua-users.json",
        pki=folder / "pki",
    )
    return config.model_copy(update={"opcua": opcua})


class Clients:
    """benchmarks/opcua_clients.py in a process of its own; its stdout read in a thread."""

    def __init__(self, url: str, args, seconds: float) -> None:
        script = Path(__file__).with_name("opcua_clients.py")
        command = [sys.executable, str(script), url, str(args.opcua_clients)]
        command += ["--interval-ms", str(args.opcua_interval_ms), "--seconds", f"{seconds:.0f}"]
        self.ready = False
        self.counting = False
        self.gone = False
        self.result: dict | None = None
        self.process = subprocess.Popen(
            command, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True
        )
        self._reader = threading.Thread(target=self._read, name="opcua-clients", daemon=True)
        self._reader.start()

    def _read(self) -> None:
        assert self.process.stdout is not None
        for line in self.process.stdout:
            if line.strip() == "ready":
                self.ready = True
            elif line.strip() == "counting":
                self.counting = True
            elif line.startswith("{"):
                self.result = json.loads(line)
        self.gone = True

    def send(self, command: str) -> None:
        assert self.process.stdin is not None
        self.process.stdin.write(command + "\n")
        self.process.stdin.flush()

    def close(self) -> None:
        if self.process.stdin is not None and not self.process.stdin.closed:
            with contextlib.suppress(BrokenPipeError):
                self.process.stdin.close()  # the end of stdin: the clients stop
        try:
            self.process.wait(30)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait()
        self._reader.join(5)


class Counter:
    """A subscription's handler: counts data-change notifications."""

    def __init__(self) -> None:
        self.n = 0

    def datachange_notification(self, node, val, data) -> None:
        self.n += 1


async def subscribed(
    url: str, interval_ms: float, counter: Counter, ready: asyncio.Event, stop: asyncio.Event
) -> None:
    client = Client(url, timeout=30)  # anonymous: read only, all a subscription needs
    async with client:
        ns = await client.get_namespace_index(NAMESPACE)
        sub = await client.create_subscription(interval_ms, counter)
        nodes = [client.get_node(ua.NodeId(f"Cell/{p}", ns)) for p in PATHS]
        await sub.subscribe_data_change(nodes)
        ready.set()
        await stop.wait()


def read_commands(loop: asyncio.AbstractEventLoop, on_line) -> None:
    """stdin in a daemon thread (a blocked read never holds the process up)."""
    for line in sys.stdin:
        loop.call_soon_threadsafe(on_line, line.strip())
    loop.call_soon_threadsafe(on_line, "stop")


async def run(url: str, clients: int, interval_ms: float, seconds: float) -> dict:
    loop = asyncio.get_running_loop()
    stop = asyncio.Event()
    counters = [Counter() for _ in range(clients)]
    readies = [asyncio.Event() for _ in range(clients)]

    def on_line(line: str) -> None:
        if line == "count":
            for c in counters:
                c.n = 0
            print("counting", flush=True)
        elif line == "stop":
            stop.set()

    threading.Thread(target=read_commands, args=(loop, on_line), daemon=True).start()
    tasks = [
        asyncio.create_task(subscribed(url, interval_ms, c, r, stop))
        for c, r in zip(counters, readies, strict=True)
    ]
    loop.call_later(seconds, stop.set)  # bounded: stops by itself
    waiting = asyncio.gather(*(r.wait() for r in readies))
    done, _ = await asyncio.wait([waiting, *tasks], return_when=asyncio.FIRST_COMPLETED)
    if waiting not in done:  # a client failed before all were subscribed
        stop.set()
        waiting.cancel()
        for t in done:
            t.result()  # raises the client's error
    print("ready", flush=True)
    await asyncio.gather(*tasks)
    per_client = [c.n for c in counters]
    return {"clients": clients, "notifications": sum(per_client), "per_client": per_client}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("url")
    p.add_argument("clients", type=int)
    p.add_argument("--interval-ms", type=float, default=10.0, help="publishing interval")
    p.add_argument("--seconds", type=float, default=600.0, help="stop by itself after this")
    args = p.parse_args(argv)
    if not args.url.startswith("opc.tcp://127.0.0.1:"):
        p.error(f"url {args.url}: expected opc.tcp://127.0.0.1:PORT/... (localhost only)")
    # asyncua's client warns of every revised session timeout and publishing value: not news here
    logging.basicConfig(level=logging.ERROR)
    result = asyncio.run(run(args.url, args.clients, args.interval_ms, args.seconds))
    print(json.dumps(result), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
