"""The engineer secret: salted scrypt hash in the user's config folder, lock-out, bad files."""

from __future__ import annotations

import json
import stat

import pytest

from sorter_gui import paths
from sorter_gui.roles import LOCKOUT_S, MAX_FAILURES, EngineerSecret, RoleError, secret_file


def test_set_and_check_stores_only_a_salted_hash(tmp_path):
    s = EngineerSecret()
    assert s.path == secret_file() and s.path.parent == paths.config_dir()
    assert not s.is_set()
    s.set("4711", "4711")
    text = s.path.read_text()
    record = json.loads(text)
    # the secret in no field, as text or hex (the salt and hash are random hex: "4711" may
    # occur inside them by chance, so the fields are compared, not the whole text)
    assert all(v != "4711" and b"4711".hex() not in str(v) for v in record.values())
    assert '"4711"' not in text
    assert record["kdf"] == "scrypt" and len(bytes.fromhex(record["salt"])) == 16
    assert stat.S_IMODE(s.path.stat().st_mode) == 0o600
    assert s.check("4711") and not s.check("4712") and not s.check("")
    first_hash = record["hash"]
    s.set("4711", "4711")  # the same secret again: a new salt, another hash
    assert json.loads(s.path.read_text())["hash"] != first_hash
    assert EngineerSecret().check("4711")


@pytest.mark.parametrize(
    ("secret", "confirm", "why"),
    [("1234", "1235", "differ"), ("12", "12", "at least"), ("    ", "    ", "at least")],
)
def test_bad_new_secrets_are_refused(secret, confirm, why):
    s = EngineerSecret()
    with pytest.raises(RoleError, match=why):
        s.set(secret, confirm)
    assert not s.is_set()


def test_lockout_after_repeated_failures():
    now = [100.0]
    s = EngineerSecret(clock=lambda: now[0])
    s.set("secret", "secret")
    for _ in range(MAX_FAILURES):
        assert not s.check("wrong")
    with pytest.raises(RoleError, match="wait"):
        s.check("secret")  # even the right one, while locked out
    now[0] += LOCKOUT_S + 0.1
    assert s.check("secret")


def test_unreadable_file_is_named_and_never_unlocks(tmp_path):
    path = tmp_path / "engineer.json"
    path.write_text("{not json")
    s = EngineerSecret(path)
    assert s.is_set()  # a damaged file does not turn into "no PIN yet"
    with pytest.raises(RoleError, match=str(path)):
        s.check("anything")
    with pytest.raises(RoleError, match="no engineer PIN"):
        EngineerSecret(tmp_path / "missing.json").check("x")
