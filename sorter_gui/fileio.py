"""Files: reading one with an error that names it and what it is, writing one so that a crash
never leaves it half-written, and the checks shared by readers of images and JSON."""

from __future__ import annotations

import contextlib
import json
import math
import os
import stat
import tempfile
from pathlib import Path
from typing import Any

#: The image files the readers take (each is one ``cv2.imread`` decodes).
IMAGE_SUFFIXES: tuple[str, ...] = (
    ".png",
    ".jpg",
    ".jpeg",
    ".bmp",
    ".tif",
    ".tiff",
    ".webp",
    ".pgm",
)


def is_image_file(path: str | os.PathLike[str]) -> bool:
    """Whether ``path`` names an image by its suffix (any case); not whether it exists."""
    return Path(path).suffix.lower() in IMAGE_SUFFIXES


def is_int(value: Any) -> bool:
    """An integer read from a file (JSON, TOML), not a bool."""
    return isinstance(value, int) and not isinstance(value, bool)


def is_number(value: Any) -> bool:
    """A finite number read from a file (JSON, TOML), not a bool."""
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


def read_text(
    path: str | os.PathLike[str],
    what: str,
    error: type[Exception] = OSError,
    *,
    encoding: str = "utf-8",
) -> str:
    """The file's text, or ``error`` naming the file and ``what`` it is: "PATH: WHAT not
    found", "PATH: cannot read WHAT: REASON" (a folder, no permission, not UTF-8)."""
    text = read_text_if_exists(path, what, error, encoding=encoding)
    if text is None:
        raise error(f"{Path(path)}: {what} not found")
    return text


def read_text_if_exists(
    path: str | os.PathLike[str],
    what: str,
    error: type[Exception] = OSError,
    *,
    encoding: str = "utf-8",
) -> str | None:
    """:func:`read_text`, but ``None`` when there is no such file."""
    p = Path(path)
    try:
        return p.read_text(encoding=encoding)
    except FileNotFoundError:
        return None
    except UnicodeDecodeError:
        raise error(f"{p}: cannot read {what}: not UTF-8 text") from None
    except OSError as exc:
        raise error(f"{p}: cannot read {what}: {exc.strerror or exc}") from None


def _new_file_mode(target: Path) -> int:
    """The permissions ``open()`` would give: the file's own when it exists, else 0o666 less
    the process umask (``mkstemp`` makes its files private, 0o600)."""
    try:
        return stat.S_IMODE(target.stat().st_mode)
    except OSError:
        pass
    return 0o666 & ~_umask()


def _umask() -> int:
    try:  # Linux says it without changing it
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("Umask:"):
                return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    umask = os.umask(0o022)  # elsewhere: read it by setting it, and set it straight back
    os.umask(umask)
    return umask


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes, mode: int | None = None) -> Path:
    """Write ``data`` to ``path`` through a temporary file in the same folder and a rename.
    ``mode``: the file's permissions (default: as ``open()`` would make it, or as it was)."""
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    try:
        with contextlib.suppress(OSError):  # a file system without modes
            os.chmod(tmp, _new_file_mode(target) if mode is None else mode)
        with os.fdopen(fd, "wb") as handle:
            handle.write(data)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, target)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return target


def atomic_write_text(path: str | os.PathLike[str], text: str, mode: int | None = None) -> Path:
    return atomic_write_bytes(path, text.encode("utf-8"), mode)


def atomic_write_json(path: str | os.PathLike[str], obj: Any, indent: int | None = 2) -> Path:
    return atomic_write_text(path, json.dumps(obj, indent=indent) + "\n")
