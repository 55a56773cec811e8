"""The OPC UA server's users: names, roles and scrypt-hashed passwords in a file of their own
(mode 0600, ``opcua-users.json`` in the user's config folder unless ``[opcua] users`` says)::

    {"version": 1, "users": {"plc": {"role": "operator", "kdf": "scrypt", "n": 16384, "r": 8,
                                      "p": 1, "salt": "<hex>", "hash": "<hex>"}}}

:class:`LoginGate` rate-limits failed logins (per user name and in all) and logs each. No Qt, no
asyncua: ``sorter-opcua user add`` uses it without the server."""

from __future__ import annotations

import hmac
import json
import logging
import secrets
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from sorter_gui import paths
from sorter_gui.cell.remote import RemoteRole
from sorter_gui.fileio import atomic_write_text, read_text_if_exists
from sorter_gui.roles import derive_secret

log = logging.getLogger(__name__)

MIN_PASSWORD = 8
MAX_FAILURES = 5  # failed logins of one name (or 4x that in all) ...
WINDOW_S = 60.0  # ... within this long lock logins out for
LOCKOUT_S = 30.0
_N, _R, _P = 2**14, 8, 1
USER_NAME = "letters, digits, _ . - (1 to 64)"


class UsersError(ValueError):
    """An unreadable users file or a refused user (the message says which)."""


def users_file() -> Path:
    return paths.config_dir() / "opcua-users.json"


@dataclass(frozen=True)
class UserRecord:
    role: RemoteRole
    salt: bytes
    digest: bytes
    n: int = _N
    r: int = _R
    p: int = _P

    def check(self, password: str) -> bool:
        return hmac.compare_digest(
            derive_secret(password, self.salt, self.n, self.r, self.p), self.digest
        )


def _valid_name(name: str) -> bool:
    return 0 < len(name) <= 64 and all(c.isalnum() or c in "_.-" for c in name)


class UsersFile:
    def __init__(self, path: Path | None = None) -> None:
        self.path = path or users_file()

    def load(self) -> dict[str, UserRecord]:
        text = read_text_if_exists(self.path, "OPC UA users file", UsersError)
        if text is None:
            return {}
        try:
            data = json.loads(text)
            if data.get("version") != 1:
                raise ValueError("expected version 1")
            return {
                name: UserRecord(
                    RemoteRole(u["role"]),
                    bytes.fromhex(u["salt"]),
                    bytes.fromhex(u["hash"]),
                    int(u["n"]),
                    int(u["r"]),
                    int(u["p"]),
                )
                for name, u in data["users"].items()
            }
        except (ValueError, KeyError, TypeError, AttributeError) as exc:
            raise UsersError(f"{self.path}: the OPC UA users file cannot be read ({exc})") from None

    def _save(self, users: dict[str, UserRecord]) -> None:
        data = {
            "version": 1,
            "users": {
                name: {
                    "role": str(u.role),
                    "kdf": "scrypt",
                    "n": u.n,
                    "r": u.r,
                    "p": u.p,
                    "salt": u.salt.hex(),
                    "hash": u.digest.hex(),
                }
                for name, u in sorted(users.items())
            },
        }
        atomic_write_text(self.path, json.dumps(data, indent=2) + "\n", mode=0o600)

    def add(self, name: str, role: RemoteRole, password: str) -> None:
        """Add ``name`` (or set its role and password)."""
        if not _valid_name(name):
            raise UsersError(f"user name {name!r}: expected {USER_NAME}")
        if len(password) < MIN_PASSWORD or not password.strip():
            raise UsersError(f"user {name}: a password needs at least {MIN_PASSWORD} characters")
        users = self.load()
        salt = secrets.token_bytes(16)
        users[name] = UserRecord(RemoteRole(role), salt, derive_secret(password, salt, _N, _R, _P))
        self._save(users)

    def remove(self, name: str) -> None:
        users = self.load()
        if name not in users:
            raise UsersError(
                f"no user {name!r} in {self.path} (users: {', '.join(users) or 'none'})"
            )
        del users[name]
        self._save(users)


class LoginGate:
    """Checks logins against the users file, refusing all tries of a name (and, past 4x, of
    every name) for :data:`LOCKOUT_S` after :data:`MAX_FAILURES` failures in :data:`WINDOW_S`."""

    def __init__(self, users: UsersFile, clock: Callable[[], float] = time.monotonic) -> None:
        self.users = users
        self._clock = clock
        self._lock = threading.Lock()
        self._failures: dict[str, list[float]] = {}
        self._locked_until: dict[str, float] = {}

    def _locked(self, key: str, now: float) -> bool:
        return self._locked_until.get(key, 0.0) > now

    def _fail(self, key: str, now: float, limit: int) -> None:
        recent = [t for t in self._failures.get(key, []) if now - t < WINDOW_S] + [now]
        self._failures[key] = recent
        if len(recent) >= limit:
            self._locked_until[key] = now + LOCKOUT_S
            self._failures[key] = []
            log.warning("OPC UA logins %s locked out for %.0f s", key, LOCKOUT_S)

    def login(self, name: str, password: str, peer: str = "") -> RemoteRole | None:
        """The user's role, or None (logged; a locked-out name is refused unchecked)."""
        now = self._clock()
        with self._lock:
            if self._locked(f"of {name!r}", now) or self._locked("of every user", now):
                log.warning("OPC UA login of %r refused: locked out %s", name, peer)
                return None
        try:
            record = self.users.load().get(name)
        except UsersError as exc:
            log.error("%s", exc)
            return None
        if record is not None and record.check(password):
            with self._lock:
                self._failures.pop(f"of {name!r}", None)
            return record.role
        with self._lock:
            self._fail(f"of {name!r}", now, MAX_FAILURES)
            self._fail("of every user", now, 4 * MAX_FAILURES)
        log.warning(
            "OPC UA login of %r failed (%s) %s",
            name,
            "wrong password" if record else "no such user",
            peer,
        )
        return None
