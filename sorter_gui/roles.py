"""Operator and engineer roles: the engineer's PIN or password, stored salted and hashed.

Operators run jobs; engineers also calibrate, teach, change settings and jog the arm. The
secret is set at the first start and kept in the user's config folder as
``engineer.json`` (scrypt, a random 16-byte salt; the secret itself is never written)::

    {"version": 1, "kdf": "scrypt", "n": 16384, "r": 8, "p": 1, "salt": "<hex>", "hash": "<hex>"}

After :data:`MAX_FAILURES` wrong tries in a row, tries are refused for :data:`LOCKOUT_S`
seconds. No Qt here; the window's role switch is ``sorter_gui.widgets.roles``.
"""

from __future__ import annotations

import enum
import hashlib
import hmac
import json
import secrets
import time
from collections.abc import Callable
from pathlib import Path

from sorter_gui import paths
from sorter_gui.fileio import atomic_write_text, read_text_if_exists

MIN_LENGTH = 4
MAX_FAILURES = 5
LOCKOUT_S = 30.0
_N, _R, _P = 2**14, 8, 1


class Role(enum.Enum):
    OPERATOR = "operator"
    ENGINEER = "engineer"


class RoleError(ValueError):
    """A secret refused, a lock-out, or an unreadable secret file (the message says which)."""


def secret_file() -> Path:
    return paths.config_dir() / "engineer.json"


def derive_secret(secret: str, salt: bytes, n: int, r: int, p: int) -> bytes:
    return hashlib.scrypt(secret.encode("utf-8"), salt=salt, n=n, r=r, p=p, dklen=32)


class EngineerSecret:
    """The stored PIN/password of engineer mode."""

    def __init__(
        self, path: Path | None = None, clock: Callable[[], float] = time.monotonic
    ) -> None:
        self.path = path or secret_file()
        self._clock = clock
        self._failures = 0
        self._locked_until = 0.0

    def is_set(self) -> bool:
        return self.path.is_file()

    def set(self, secret: str, confirm: str) -> None:
        """Store a new secret (at the first start, or by an engineer changing it)."""
        if secret != confirm:
            raise RoleError("the two entries differ: type the same PIN or password twice")
        if len(secret) < MIN_LENGTH or not secret.strip():
            raise RoleError(f"a PIN or password needs at least {MIN_LENGTH} characters")
        salt = secrets.token_bytes(16)
        record = {
            "version": 1,
            "kdf": "scrypt",
            "n": _N,
            "r": _R,
            "p": _P,
            "salt": salt.hex(),
            "hash": derive_secret(secret, salt, _N, _R, _P).hex(),
        }
        atomic_write_text(self.path, json.dumps(record, indent=2) + "\n", mode=0o600)

    def _record(self) -> tuple[bytes, bytes, int, int, int]:
        text = read_text_if_exists(self.path, "engineer PIN file", RoleError)
        if text is None:
            raise RoleError("no engineer PIN is set yet")
        try:
            data = json.loads(text)
            if data.get("kdf") != "scrypt" or data.get("version") != 1:
                raise ValueError("expected version 1, kdf scrypt")
            return (
                bytes.fromhex(data["salt"]),
                bytes.fromhex(data["hash"]),
                int(data["n"]),
                int(data["r"]),
                int(data["p"]),
            )
        except (ValueError, KeyError, TypeError, AttributeError) as exc:
            raise RoleError(
                f"{self.path}: the engineer PIN file cannot be read ({exc}); delete it to set a"
                " new PIN at the next start"
            ) from None

    def check(self, secret: str) -> bool:
        """True for the right secret. Raises :class:`RoleError` while locked out or when the
        file is unreadable."""
        now = self._clock()
        if now < self._locked_until:
            raise RoleError(
                f"too many wrong tries: wait {self._locked_until - now:.0f} s and try again"
            )
        salt, digest, n, r, p = self._record()
        ok = hmac.compare_digest(derive_secret(secret, salt, n, r, p), digest)
        if ok:
            self._failures = 0
            return True
        self._failures += 1
        if self._failures >= MAX_FAILURES:
            self._failures = 0
            self._locked_until = now + LOCKOUT_S
        return False
