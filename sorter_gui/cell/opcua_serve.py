"""``sorter-job --serve``: the headless cell waits for the line's OPC UA commands until Ctrl+C
(or SIGTERM / SIGHUP: the arm is emergency-stopped first, as for a job)."""

from __future__ import annotations

import logging
import sys
import threading

from sorter_gui.cell.backends import CellParts
from sorter_gui.cell.opcua_server import OpcuaError, OpcuaServer
from sorter_gui.cell.records import JobRecords
from sorter_gui.cell.remote import ControlMode
from sorter_gui.cell.remote_headless import HeadlessCell
from sorter_gui.hardware.exit_guard import ExitGuard, ExitSignal

log = logging.getLogger(__name__)


def serve(parts: CellParts, records: JobRecords | None, out=sys.stderr) -> int:
    """Serve until interrupted. Headless there is no window to switch modes: ``--serve`` is
    the local act that puts the cell in Remote mode."""
    config = parts.config.opcua
    cell = HeadlessCell(parts, records, config.recipes, mode=ControlMode.REMOTE)
    guard = ExitGuard(parts.arm.emergency_stop).install()
    try:
        cell.open()
        server = OpcuaServer(config, cell)
        try:
            server.start()
        except OpcuaError:
            cell.close()
            raise
        print(
            f"sorter-job: serving the cell on {config.endpoint} (Remote mode); Ctrl+C ends",
            file=out,
            flush=True,
        )
        try:
            threading.Event().wait()
        except KeyboardInterrupt as exc:
            why = exc.why if isinstance(exc, ExitSignal) else "interrupted by Ctrl+C (SIGINT)"
            if cell.job is not None and cell.running:
                cell.job.interrupt(why)
            parts.arm.emergency_stop()
            cell.wait(10.0)
            raise
        finally:
            server.stop()
            cell.close()
    finally:
        guard.uninstall()
    return 0
