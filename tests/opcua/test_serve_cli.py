"""``sorter-job --serve`` as the line runs it: a real process waiting for OPC UA commands."""

from __future__ import annotations

import asyncio
import os
import signal
import socket
import subprocess
import sys

import pytest
from opcua_client import PASSWORDS, connect

from sorter_gui.config import save_toml
from sorter_gui.sim.cell_config import sim_config

CLI = [sys.executable, "-m", "sorter_gui.cell.job_cli"]


def _config(tmp_path, opcua_config, users):
    path = tmp_path / "cell.toml"
    # the kind table: the line's job ends done with every part picked
    config = sim_config(tmp_path / "jobs.sqlite", parts=3, time_scale=0.02, table="apart")
    save_toml(
        path,
        config.model_copy(update={"opcua": opcua_config.model_copy(update={"users": users.path})}),
    )
    return path


def test_serve_runs_a_job_for_the_line_and_ends_on_ctrl_c(tmp_path, opcua_config, users):
    proc = subprocess.Popen(
        [*CLI, "--config", str(_config(tmp_path, opcua_config, users)), "--serve"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        for line in proc.stderr:  # the lines before it: where files go
            if "serving the cell on" in line:
                break
        else:
            raise AssertionError(f"no serving line; exit {proc.wait()}")
        assert opcua_config.endpoint in line and "Remote mode" in line

        async def job():
            async with connect(opcua_config.endpoint, "plc", PASSWORDS["plc"]) as c:
                status, text = await c.start()
                assert status.is_good(), text
                await c.wait_for("Job/Id", lambda v: v > 0)
                await c.wait_for("State/CurrentState", "Idle", timeout_s=90)
                return await c.read("Job/PartsDone")

        assert asyncio.run(job()) >= 3
        proc.send_signal(signal.SIGINT)
        assert proc.wait(30) == 130
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        proc.stderr.close()
        proc.stdout.close()


def command_name(command: list[str]) -> str:
    return "sorter-job" if "--serve" in command else "sorter-gui"


@pytest.mark.parametrize(
    "command",
    [[*CLI, "--serve"], [sys.executable, "-m", "sorter_gui.app", "--opcua", "--quit-after", "5"]],
    ids=["sorter-job --serve", "sorter-gui --opcua"],
)
def test_a_taken_port_is_one_line_naming_it(tmp_path, opcua_config, users, command):
    port = int(opcua_config.endpoint.rsplit(":", 1)[1].split("/")[0])
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", port))
        taken.listen()
        done = subprocess.run(
            [*command, "--config", str(_config(tmp_path, opcua_config, users))],
            capture_output=True,
            text=True,
            timeout=120,
        )
    assert done.returncode == 2
    # (the offscreen Qt platform may add its own notes to stderr)
    (line,) = [line for line in done.stderr.splitlines() if "opcua.endpoint" in line]
    assert (
        f"port {port}" in line
        and "is taken" in line
        and line.startswith(f"{command_name(command)}: ")
    )
    assert "Traceback" not in done.stderr


def test_sorter_gui_opcua_serves_while_the_window_runs(tmp_path, opcua_config, users):
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "sorter_gui.app",
            "--config",
            str(_config(tmp_path, opcua_config, users)),
            "--opcua",
            "--quit-after",
            "60",
            "--log-file",
            str(tmp_path / "gui.log"),
        ],
        stdout=subprocess.DEVNULL,  # (a pipe nobody reads would block the process)
        stderr=subprocess.DEVNULL,
        env={**os.environ, "QT_QPA_PLATFORM": "offscreen"},
    )
    try:

        async def read_state():
            loop = asyncio.get_running_loop()
            deadline = loop.time() + 60
            while True:  # the window takes a while to come up: retry until the server answers
                try:
                    async with connect(opcua_config.endpoint, "mes", PASSWORDS["mes"]) as c:
                        return await c.read("State/CurrentState"), await c.read("ControlMode")
                except (TimeoutError, OSError):
                    if loop.time() > deadline:
                        raise
                    await asyncio.sleep(0.2)

        assert asyncio.run(read_state()) == ("Idle", "Local")
        proc.send_signal(signal.SIGTERM)
        proc.wait(30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert "OPC UA server on" in (tmp_path / "gui.log").read_text()
