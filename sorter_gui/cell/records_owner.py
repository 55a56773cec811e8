"""Which process owns a running job in the records, and whether it still runs (a job left
``running`` by a process that is gone is read as ``interrupted``)."""

from __future__ import annotations

import os
import socket
import sys
from pathlib import Path
from typing import Any

from sorter_gui.domain.states import LIVE_STATES, RecordedState
from sorter_gui.hardware.port_lock import pid_alive


def _process_start(pid: int) -> str | None:
    """The kernel's start time of ``pid`` (Linux), None where unknown or the process is gone
    (a zombie counts as gone)."""
    try:
        text = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    rest = text.rsplit(")", 1)[-1].split()
    if not rest or rest[0] in ("Z", "X"):
        return None
    return rest[19] if len(rest) > 19 else None


def _program() -> str:
    argv = getattr(sys, "orig_argv", sys.argv)
    if "-m" in argv[:-1]:
        return argv[argv.index("-m") + 1]
    return Path(sys.argv[0]).name or "python"


def owner_of_this_process() -> dict[str, Any]:
    return {
        "host": socket.gethostname(),
        "pid": os.getpid(),
        "start": _process_start(os.getpid()),
        "program": _program(),
    }


def owner_alive(owner: dict[str, Any] | None) -> bool:
    """Whether the process that wrote ``owner`` still runs (a job of another host counts as
    alive: there is no telling from here)."""
    if not owner:
        return False
    if owner.get("host") != socket.gethostname():
        return True
    pid = int(owner.get("pid") or 0)
    if pid <= 0:
        return False
    if Path("/proc/self/stat").exists():
        start = _process_start(pid)
        return start is not None and (owner.get("start") in (None, start))
    return pid_alive(pid)


def seen_as_left(job: dict[str, Any], owner: dict[str, Any] | None) -> dict[str, Any]:
    """``job`` as a reader should see it: one left ``running`` / ``paused`` by a process that is
    gone is ``interrupted`` (the next start of a job marks it so in the file)."""
    if job["state"] in LIVE_STATES and not owner_alive(owner):
        job = {
            **job,
            "state": RecordedState.INTERRUPTED.value,
            "reason": f"{owner_name(owner)} is gone; resume it",
        }
    return job


def owner_name(owner: dict[str, Any] | None) -> str:
    return f"{owner.get('program')} (pid {owner.get('pid')})" if owner else "its process"
