"""The cell's OPC UA server (asyncua) in a thread of its own with its own event loop.

The cell's events (any thread) are handed to the loop and published there; methods run the
cell's commands (:mod:`sorter_gui.cell.opcua_methods`). Stopping the server, or a client going
away, never calls the cell: a running job goes on and the arm is not touched."""

from __future__ import annotations

import asyncio
import datetime as dt
import json
import logging
import threading
from collections.abc import Awaitable, Callable
from pathlib import Path
from typing import Any
from urllib.parse import urlparse

from asyncua import Server, ua
from asyncua.crypto.permission_rules import User, UserRole

from sorter_gui.cell.job_events import JobCounts, PickOutcome
from sorter_gui.cell.opcua_methods import add_methods
from sorter_gui.cell.opcua_pki import setup_security
from sorter_gui.cell.opcua_space import Space, build_space, detections_json
from sorter_gui.cell.opcua_users import LoginGate, UsersFile
from sorter_gui.cell.recipes import recipe_names
from sorter_gui.cell.remote import RemoteCell, RemoteRole
from sorter_gui.config import OpcuaConfig
from sorter_gui.domain.states import PickStatus

log = logging.getLogger(__name__)
STATUS_POLL_S = 0.25


class _NoStartTraceback(logging.Filter):
    """asyncua logs a failed start with its traceback; the server reports it in one line."""

    def filter(self, record: logging.LogRecord) -> bool:
        return "error starting server" not in record.getMessage()


logging.getLogger("asyncua.server.server").addFilter(_NoStartTraceback())
# asyncua logs every request and every node it loads at INFO: the cell's log keeps its warnings
logging.getLogger("asyncua").setLevel(logging.WARNING)


class OpcuaError(RuntimeError):
    """The server could not start (one line, naming the endpoint)."""


class CellUsers:
    """asyncua's user manager: the users file through a :class:`LoginGate`; anonymous read only
    or refused."""

    def __init__(self, gate: LoginGate, anonymous: str) -> None:
        self.gate = gate
        self.anonymous = anonymous
        self.roles: dict[str, RemoteRole] = {}

    def get_user(
        self,
        iserver: Any,
        username: str | None = None,
        password: str | None = None,
        certificate: Any = None,
    ) -> User | None:
        if not username:
            if self.anonymous == "refuse":
                log.warning("OPC UA: an anonymous session refused (opcua.anonymous = refuse)")
                return None
            return User(role=UserRole.Anonymous)
        role = self.gate.login(username, password or "")
        if role is None:
            return None
        self.roles[username] = role
        return User(role=UserRole.User, name=username)


class OpcuaServer:
    def __init__(
        self,
        config: OpcuaConfig,
        cell: RemoteCell,
        users: UsersFile | None = None,
        pki: Path | None = None,
    ) -> None:
        self.config = config
        self.cell = cell
        self.users = CellUsers(LoginGate(users or UsersFile(config.users)), config.anonymous)
        self.pki = pki or config.pki
        self._loop: asyncio.AbstractEventLoop | None = None
        self._thread: threading.Thread | None = None
        self._queue: asyncio.Queue[Callable[[], Awaitable[None]]] | None = None
        self._stopping: asyncio.Event | None = None
        self._space: Space | None = None
        self._per_part: dict[str, dict[str, int]] = {}
        self._job: Any = None
        self._finished_event: Any = None

    @property
    def endpoint(self) -> str:
        return self.config.endpoint

    # --- life (the caller's thread) ------------------------------------------------------

    def start(self, timeout_s: float = 30.0) -> None:
        """Serve until :meth:`stop`; :class:`OpcuaError` when it cannot (e.g. a taken port)."""
        ready: dict[str, Any] = {}
        started = threading.Event()
        self._thread = threading.Thread(
            target=self._main, args=(ready, started), name="opcua", daemon=True
        )
        self._thread.start()
        if not started.wait(timeout_s):
            raise OpcuaError(
                f"opcua.endpoint {self.endpoint}: the server did not start within {timeout_s:.0f} s"
            )
        if "error" in ready:
            self._thread.join(5.0)
            self._thread = None
            raise OpcuaError(ready["error"])
        feed = self.cell.tracker.feed
        feed.state_changed.connect(self._on_state)
        feed.mode_changed.connect(self._on_mode)
        feed.job_started.connect(self._on_job)
        feed.recipe_changed.connect(self._on_recipe)
        log.info("OPC UA server on %s", self.endpoint)

    def stop(self) -> None:
        feed = self.cell.tracker.feed
        for sig, slot in (
            (feed.state_changed, self._on_state),
            (feed.mode_changed, self._on_mode),
            (feed.job_started, self._on_job),
            (feed.recipe_changed, self._on_recipe),
        ):
            sig.disconnect(slot)
        self._unbind_job()
        if self._loop is not None and self._stopping is not None:
            self._loop.call_soon_threadsafe(self._stopping.set)
        if self._thread is not None:
            self._thread.join(15.0)
            self._thread = None

    # --- the server's thread ---------------------------------------------------------------

    def _main(self, ready: dict[str, Any], started: threading.Event) -> None:
        try:
            asyncio.run(self._serve(ready, started))
        except BaseException as exc:  # reported to start(); the server is gone
            if not started.is_set():
                ready["error"] = f"opcua: {exc}"
                started.set()
            else:
                log.exception("OPC UA server failed")

    async def _serve(self, ready: dict[str, Any], started: threading.Event) -> None:
        self._loop = asyncio.get_running_loop()
        self._queue = asyncio.Queue()
        self._stopping = asyncio.Event()
        server = Server(user_manager=self.users)  # type: ignore[arg-type]
        await server.init()
        server.set_endpoint(self.endpoint)
        server.set_server_name("sorter-gui cell")
        await setup_security(server, self.config, self.pki)
        space = await build_space(server)
        await add_methods(space.cell, space.ns, self.cell, self.users.roles)
        etype = await server.create_custom_event_type(
            space.ns,
            "JobFinishedEventType",
            ua.ObjectIds.BaseEventType,
            [
                ("JobId", ua.VariantType.Int32),
                ("State", ua.VariantType.String),
                ("Summary", ua.VariantType.String),
            ],
        )
        self._finished_event = await server.get_event_generator(etype, space.cell)
        self._space = space
        await self._publish_all()
        try:
            await server.start()
        except OSError as exc:
            url = urlparse(self.endpoint)
            why = (
                "is taken (another program listens there)"
                if exc.errno in (98, 48, 10048)
                else f"cannot be used: {exc.strerror or exc}"
            )
            ready["error"] = (
                f"opcua.endpoint {self.endpoint}: port {url.port} on {url.hostname} {why}"
            )
            started.set()
            return
        started.set()
        try:
            writer = asyncio.create_task(self._write_loop())
            poller = asyncio.create_task(self._poll_loop())
            await self._stopping.wait()
            writer.cancel()
            poller.cancel()
        finally:
            await server.stop()

    async def _publish_all(self) -> None:
        assert self._space is not None
        state, reason = self.cell.tracker.state
        await self._space.publish_state(str(state), reason)
        await self._space.publish("ControlMode", str(self.cell.tracker.mode))
        await self._space.publish("Recipes", list(recipe_names(self.config.recipes)))
        await self._space.publish_status(await asyncio.to_thread(self.cell.status))

    async def _write_loop(self) -> None:
        assert self._queue is not None
        while True:
            write = await self._queue.get()
            try:
                await write()
            except Exception:
                log.exception("OPC UA: publishing a value failed")

    async def _poll_loop(self) -> None:
        assert self._space is not None
        while True:
            await self._space.publish_status(await asyncio.to_thread(self.cell.status))
            await asyncio.sleep(STATUS_POLL_S)

    # --- the cell's events (any thread) -------------------------------------------------------

    def _post(self, write: Callable[[], Awaitable[None]]) -> None:
        loop, queue = self._loop, self._queue
        if loop is not None and queue is not None and not loop.is_closed():
            loop.call_soon_threadsafe(queue.put_nowait, write)

    def _values(self, *pairs: tuple[str, Any]) -> None:
        space = self._space

        async def write() -> None:
            assert space is not None
            for path, value in pairs:
                await space.publish(path, value)

        self._post(write)

    def _on_state(self, state: str, reason: str) -> None:
        space = self._space
        self._post(lambda: space.publish_state(state, reason))  # type: ignore[union-attr]

    def _on_mode(self, mode: str, who: str) -> None:
        self._values(("ControlMode", mode))

    def _on_recipe(self, name: str) -> None:
        self._values(("Recipe", name))

    def _on_job(self, job: Any) -> None:
        self._unbind_job()
        self._job = job
        self._per_part = {}
        events = job.events
        events.state_changed.connect(self._on_job_state)
        events.counts_changed.connect(self._on_counts)
        events.pick_changed.connect(self._on_pick)
        events.detected.connect(self._on_detected)
        events.finished.connect(self._on_finished)
        self._values(
            ("Job/Id", 0),
            ("Job/Started", dt.datetime.now(dt.UTC)),
            ("Job/PerPart", "{}"),
            ("Job/PartsFound", 0),
            ("Job/PartsDone", 0),
            ("Job/PartsFailed", 0),
            ("Job/PartsLeft", 0),
        )

    def _unbind_job(self) -> None:
        job, self._job = self._job, None
        if job is None:
            return
        events = job.events
        for sig, slot in (
            (events.state_changed, self._on_job_state),
            (events.counts_changed, self._on_counts),
            (events.pick_changed, self._on_pick),
            (events.detected, self._on_detected),
            (events.finished, self._on_finished),
        ):
            sig.disconnect(slot)

    def _on_job_state(self, state: Any, reason: str) -> None:
        job = self._job
        job_id = int(getattr(job, "job_id", 0) or 0) if job is not None else 0
        self._values(("Job/JobState", str(state)), ("Job/Id", job_id))

    def _on_counts(self, counts: JobCounts) -> None:
        self._values(
            ("Job/PartsFound", counts.found),
            ("Job/PartsDone", counts.done),
            ("Job/PartsFailed", counts.failed),
            ("Job/PartsLeft", counts.left),
            ("Job/SecondsPerPick", round(counts.seconds_per_pick or 0.0, 3)),
        )

    def _on_pick(self, outcome: PickOutcome) -> None:
        t = outcome.task
        pairs: list[tuple[str, Any]] = [
            ("Job/CurrentPick/TaskId", t.id),
            ("Job/CurrentPick/Part", t.category_name),
            ("Job/CurrentPick/X", float(t.pick[0])),
            ("Job/CurrentPick/Y", float(t.pick[1])),
            ("Job/CurrentPick/R", float(t.r)),
            ("Job/CurrentPick/Status", str(outcome.status)),
        ]
        if outcome.status in (PickStatus.DONE, PickStatus.FAILED, PickStatus.MISSED):
            tally = self._per_part.setdefault(t.category_name, {"done": 0, "failed": 0})
            tally["done" if outcome.status is PickStatus.DONE else "failed"] += 1
            pairs.append(("Job/PerPart", json.dumps(self._per_part, sort_keys=True)))
        self._values(*pairs)

    def _on_detected(self, round: int, frame: Any, tasks: tuple[Any, ...]) -> None:
        self._values(
            ("Detections/Round", round),
            ("Detections/Count", len(tasks)),
            ("Detections/Results", detections_json(tasks)),
        )

    def _on_finished(self, summary: dict[str, Any]) -> None:
        job = self._job
        job_id = int(getattr(job, "job_id", 0) or 0) if job is not None else 0
        text = json.dumps({"job_id": job_id, **summary}, default=str)
        generator = self._finished_event

        async def fire() -> None:
            event = generator.event
            event.JobId, event.State, event.Summary = job_id, str(summary.get("state", "")), text
            event.Severity = 100 if summary.get("state") == "done" else 500
            await generator.trigger(message=f"job {job_id} {summary.get('state', '')}")

        self._post(fire)
