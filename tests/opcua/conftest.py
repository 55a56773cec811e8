"""OPC UA tests: the real server (asyncua) on a free local port, serving the simulated cell
headless, and real asyncua clients."""

from __future__ import annotations

import threading
import time

import pytest
from opcua_client import PASSWORDS, ROLES, free_port

from sorter_gui.cell.backends import build_cell
from sorter_gui.cell.opcua_server import OpcuaServer
from sorter_gui.cell.opcua_users import UsersFile
from sorter_gui.cell.records import JobRecords
from sorter_gui.cell.remote_headless import HeadlessCell
from sorter_gui.config import OpcuaConfig
from sorter_gui.sim.cell_config import sim_config


@pytest.fixture(autouse=True)
def no_leaks():
    before = set(threading.enumerate())
    yield
    deadline = time.monotonic() + 5.0
    while True:
        extra = [
            t
            for t in threading.enumerate()
            if t not in before and t.is_alive() and not isinstance(t, threading._DummyThread)
        ]
        if not extra or time.monotonic() > deadline:
            break
        time.sleep(0.02)  # only while stopped threads wind down
    assert not extra, "test left threads running: " + ", ".join(t.name for t in extra)


@pytest.fixture
def users(tmp_path) -> UsersFile:
    users = UsersFile(tmp_path / "users.json")
    for name, role in ROLES.items():
        users.add(name, role, PASSWORDS[name])
    return users


@pytest.fixture
def opcua_config(tmp_path) -> OpcuaConfig:
    return OpcuaConfig(
        enabled=True,
        endpoint=f"opc.tcp://127.0.0.1:{free_port()}/sorter",
        security=["None"],
        recipes=tmp_path / "recipes",
        pki=tmp_path / "pki",
    )


@pytest.fixture
def cell(tmp_path):
    # the kind table: the jobs driven over OPC UA end done with every part picked
    config = sim_config(tmp_path / "jobs.sqlite", parts=4, time_scale=0.02, table="apart")
    parts = build_cell(config)
    records = JobRecords(tmp_path / "jobs.sqlite")
    cell = HeadlessCell(parts, records, recipes=tmp_path / "recipes")
    cell.open()
    yield cell
    cell.close()
    records.close()


@pytest.fixture
def server(opcua_config, cell, users):
    server = OpcuaServer(opcua_config, cell, users)
    server.start()
    yield server
    server.stop()
