"""One controller per device: a lock file naming the program and process that holds a port.

The lock is an ``flock`` on a small file in the user's runtime folder (``$XDG_RUNTIME_DIR``, else
the temp folder), named after the device's real path (so ``/dev/serial/by-id/...`` and the
``/dev/ttyUSB0`` it points to are one lock). The kernel drops an ``flock`` when its process ends,
however it ends (kill -9 included), so the lock of a dead process is stale by construction and
is simply taken over; the file's text (``{"program": ..., "pid": ...}``) only says who holds it.
Where ``fcntl`` does not exist the file's pid is checked for liveness instead.
"""

from __future__ import annotations

import contextlib
import json
import logging
import os
import re
import sys
import tempfile
from pathlib import Path
from typing import IO

from sorter_gui.domain.arm import ArmInUse

try:
    import fcntl
except ImportError:  # pragma: no cover - not POSIX
    fcntl = None  # type: ignore[assignment]

log = logging.getLogger(__name__)


def program_name() -> str:
    """This process's program name as a user would recognise it (``sorter-job``)."""
    name = Path(sys.argv[0]).name if sys.argv and sys.argv[0] else ""
    return name or "python"


def lock_dir() -> Path:
    runtime = os.environ.get("XDG_RUNTIME_DIR")
    if runtime and Path(runtime).is_dir():
        base = Path(runtime) / "sorter-gui"
    else:
        uid = os.getuid() if hasattr(os, "getuid") else "user"
        base = Path(tempfile.gettempdir()) / f"sorter-gui-{uid}"
    base.mkdir(mode=0o700, parents=True, exist_ok=True)
    return base


def lock_path(port: str) -> Path:
    real = os.path.realpath(port)
    slug = re.sub(r"[^A-Za-z0-9._-]+", "-", real).strip("-") or "port"
    return lock_dir() / f"arm-{slug}.lock"


def pid_alive(pid: int) -> bool:
    """Whether a process with this id exists (one of another user counts)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


class PortLock:
    """``with PortLock(port, program): ...`` holds the port for this process or raises
    :class:`ArmInUse` naming the holder. Re-entrant within one process is not needed and not
    supported: one :class:`PortLock` per open port."""

    def __init__(self, port: str, program: str | None = None) -> None:
        self.port = port
        self.program = program or program_name()
        self.path = lock_path(port)
        self._file: IO[str] | None = None

    @property
    def held(self) -> bool:
        return self._file is not None

    def holder(self) -> tuple[str, int | None]:
        """(program, pid) written in the lock file (``("another program", None)`` if unreadable)."""
        try:
            data = json.loads(self.path.read_text(encoding="utf-8"))
            return str(data["program"]), int(data["pid"])
        except (OSError, ValueError, KeyError, TypeError):
            return "another program", None

    def acquire(self) -> None:
        if self._file is not None:
            return
        handle = open(self.path, "a+", encoding="utf-8")  # noqa: SIM115 - held until release
        try:
            if fcntl is not None:
                try:
                    fcntl.flock(handle.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
                except BlockingIOError:
                    program, pid = self.holder()
                    raise ArmInUse(self.port, program, pid) from None
            else:  # pragma: no cover - not POSIX
                program, pid = self.holder()
                if pid is not None and pid != os.getpid() and pid_alive(pid):
                    raise ArmInUse(self.port, program, pid)
            stale = self.holder()
            if stale[1] is not None and stale[1] != os.getpid():
                log.info(
                    "taking over the stale lock of %s (pid %d, no longer running) on %s",
                    stale[0],
                    stale[1],
                    self.port,
                )
            handle.seek(0)
            handle.truncate()
            json.dump({"program": self.program, "pid": os.getpid(), "port": self.port}, handle)
            handle.flush()
        except BaseException:
            handle.close()
            raise
        self._file = handle

    def release(self) -> None:
        handle, self._file = self._file, None
        if handle is None:
            return
        with contextlib.suppress(OSError):
            handle.seek(0)
            handle.truncate()
            handle.flush()
        handle.close()  # drops the flock

    def __enter__(self) -> PortLock:
        self.acquire()
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()
