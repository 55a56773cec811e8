"""The OPC UA tests' users, and a test's asyncua client: connect as a user (or anonymously),
call the cell's methods and get the status code and text back, collect data changes."""

from __future__ import annotations

import asyncio
import socket
from contextlib import asynccontextmanager
from typing import Any

from asyncua import Client, ua

from sorter_gui.cell.opcua_space import NAMESPACE
from sorter_gui.cell.remote import RemoteRole

PASSWORDS = {"plc": "operator-pw-1", "mes": "viewer-pw-1", "eng": "engineer-pw-1"}
ROLES = {"plc": RemoteRole.OPERATOR, "mes": RemoteRole.VIEWER, "eng": RemoteRole.ENGINEER}


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@asynccontextmanager
async def connect(url: str, user: str | None = None, password: str | None = None):
    client = Client(url, timeout=10)
    if user is not None:
        client.set_user(user)
        client.set_password(password or "")
    async with client:
        yield Cell(client, await client.get_namespace_index(NAMESPACE))


class Cell:
    def __init__(self, client: Client, ns: int) -> None:
        self.client, self.ns = client, ns

    def node(self, path: str):
        return self.client.get_node(ua.NodeId(f"Cell/{path}", self.ns))

    async def read(self, path: str) -> Any:
        return await self.node(path).read_value()

    async def call(self, method: str, *args: ua.Variant) -> tuple[ua.StatusCode, str]:
        request = ua.CallMethodRequest()
        request.ObjectId = ua.NodeId("Cell", self.ns)
        request.MethodId = ua.NodeId(f"Cell/{method}", self.ns)
        request.InputArguments = list(args)
        (result,) = await self.client.uaclient.call([request])
        text = result.OutputArguments[0].Value if result.OutputArguments else ""
        return result.StatusCode, text

    async def start(self, resume: int = 0, retries: int = -1) -> tuple[ua.StatusCode, str]:
        return await self.call(
            "Start",
            ua.Variant(resume, ua.VariantType.Int32),
            ua.Variant(retries, ua.VariantType.Int32),
        )

    async def wait_for(self, path: str, want: Any, timeout_s: float = 60.0) -> Any:
        """Poll ``path`` until it reads ``want`` (or ``want(value)`` is true)."""
        loop = asyncio.get_running_loop()
        deadline = loop.time() + timeout_s
        while True:
            value = await self.read(path)
            if want(value) if callable(want) else value == want:
                return value
            if loop.time() > deadline:
                raise AssertionError(
                    f"timed out waiting for {path} (last {value!r}, wanted {want!r})"
                )
            await asyncio.sleep(0.01)


class Changes:
    """A subscription's data changes, by path."""

    def __init__(self) -> None:
        self.seen: dict[str, list[Any]] = {}
        self.paths: dict[Any, str] = {}
        self.changed = asyncio.Event()

    def datachange_notification(self, node: Any, val: Any, data: Any) -> None:
        self.seen.setdefault(self.paths[node.nodeid], []).append(val)
        self.changed.set()

    def event_notification(self, event: Any) -> None:
        self.seen.setdefault("events", []).append(event)
        self.changed.set()


async def subscribe(cell: Cell, paths: list[str], events: bool = False) -> Changes:
    changes = Changes()
    sub = await cell.client.create_subscription(20, changes)
    nodes = [cell.node(p) for p in paths]
    for p, n in zip(paths, nodes, strict=True):
        changes.paths[n.nodeid] = p
    await sub.subscribe_data_change(nodes)
    if events:
        etype = await cell.client.nodes.base_event_type.get_child(f"{cell.ns}:JobFinishedEventType")
        await sub.subscribe_events(cell.client.get_node(ua.NodeId("Cell", cell.ns)), etype)
    return changes
