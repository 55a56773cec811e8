"""``sorter-gui --opcua``: the window's cell served, its Local / Remote switch, a remote start
shown in the window's log panel with who asked."""

from __future__ import annotations

import asyncio
import logging
import threading

import pytest
from asyncua import ua
from opcua_client import PASSWORDS, connect
from PySide6.QtCore import QCoreApplication, QEvent

from sorter_gui.app_opcua import serve_window
from sorter_gui.cell.backends import build_cell
from sorter_gui.cell.services import make_services
from sorter_gui.sim.cell_config import sim_config
from sorter_gui.widgets.main_window import MainWindow


@pytest.fixture
def window(tmp_path, opcua_config, users, monkeypatch):
    # the kind table: the job started over OPC UA picks every part
    config = sim_config(tmp_path / "jobs.sqlite", parts=3, time_scale=0.05, table="apart")
    config = config.model_copy(
        update={"opcua": opcua_config.model_copy(update={"users": users.path})}
    )
    services = make_services(build_cell(config), tmp_path / "cell.toml", preview_width=640)
    w = MainWindow(services)
    w.show()
    services.start()
    server = serve_window(w, services)
    yield w
    server.stop()
    w.remote_toggle.disconnect_feed()
    w.close()
    services.shutdown()
    w.deleteLater()
    QCoreApplication.sendPostedEvents(None, QEvent.Type.DeferredDelete)


def in_thread(qtbot, scenario, timeout_ms=60_000):
    """Run a client scenario in a thread of its own while the GUI thread serves the window."""
    outcome: dict = {}

    def run() -> None:
        try:
            outcome["value"] = asyncio.run(scenario())
        except BaseException as exc:
            outcome["error"] = exc

    thread = threading.Thread(target=run, name="opcua-client")
    thread.start()
    qtbot.waitUntil(lambda: not thread.is_alive(), timeout=timeout_ms)
    if "error" in outcome:
        raise outcome["error"]
    return outcome.get("value")


def test_the_window_switches_remote_and_shows_who_started(qtbot, window, caplog):
    endpoint = window.services.parts.config.opcua.endpoint
    toggle = window.remote_toggle
    assert toggle.text() == "Local" and not toggle.isChecked()
    qtbot.waitUntil(lambda: window.services.job.not_ready() is None, timeout=20_000)

    async def refused():
        async with connect(endpoint, "plc", PASSWORDS["plc"]) as c:
            return (await c.start())[0].value

    assert in_thread(qtbot, refused) == ua.StatusCodes.BadUserAccessDenied
    assert not window.services.job.running
    toggle.click()
    assert toggle.text() == "Remote"

    async def whole_job():
        async with connect(endpoint, "plc", PASSWORDS["plc"]) as c:
            assert await c.read("ControlMode") == "Remote"
            status, text = await c.start()
            assert status.is_good(), text
            await c.wait_for("State/CurrentState", "Running")
            await c.wait_for("State/CurrentState", "Idle", timeout_s=90)
            return await c.read("Job/PartsDone")

    with caplog.at_level(logging.INFO):
        done = in_thread(qtbot, whole_job, timeout_ms=120_000)
    assert done >= 3
    assert "remote start by plc (operator)" in caplog.text
    qtbot.waitUntil(lambda: "remote start by plc" in window.log_panel.toPlainText(), timeout=5_000)


def test_the_window_e_stop_and_a_remote_reset(qtbot, window):
    endpoint = window.services.parts.config.opcua.endpoint
    window.remote_toggle.click()
    window.services.job.estop()  # as the window's E-STOP button does

    async def scenario():
        async with connect(endpoint, "plc", PASSWORDS["plc"]) as c:
            await c.wait_for("State/CurrentState", "Faulted")
            assert "the window" in await c.read("State/Reason")
            await c.wait_for("Arm/EmergencyStop", True)
            status, text = await c.call("ResetFault")
            assert status.is_good(), text
            assert await c.read("State/CurrentState") == "Idle"
            await c.wait_for("Arm/EmergencyStop", False)

    in_thread(qtbot, scenario)
    assert not window.services.arm.estopped
