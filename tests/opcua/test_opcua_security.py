"""Security as a line expects it: signed and encrypted endpoints with a server certificate made
on first start and a trust list, users with hashed passwords, anonymous read only or refused,
failed logins rate-limited and logged."""

from __future__ import annotations

import asyncio
import json
import logging
import shutil
import stat

import pytest
from asyncua import Client, ua
from asyncua.crypto.cert_gen import setup_self_signed_certificate
from asyncua.crypto.security_policies import SecurityPolicyBasic256Sha256
from cryptography.x509.oid import ExtendedKeyUsageOID
from opcua_client import PASSWORDS, connect

from sorter_gui.cell.opcua_server import OpcuaServer
from sorter_gui.cell.opcua_users import LOCKOUT_S, MAX_FAILURES, LoginGate, UsersError, UsersFile
from sorter_gui.cell.remote import RemoteRole

CLIENT_URI = "urn:sorter-tests:client"


async def _client_cert(folder):
    key, cert = folder / "client_key.pem", folder / "client_cert.der"
    await setup_self_signed_certificate(
        key,
        cert,
        CLIENT_URI,
        "localhost",
        [ExtendedKeyUsageOID.CLIENT_AUTH],
        {"commonName": "test client"},
    )
    return key, cert


async def _secure_read(url, key, cert, mode):
    client = Client(url, timeout=5)
    client.application_uri = CLIENT_URI
    client.set_user("plc")
    client.set_password(PASSWORDS["plc"])
    await client.set_security(SecurityPolicyBasic256Sha256, str(cert), str(key), mode=mode)
    async with client:
        ns = await client.get_namespace_index("urn:sorter-gui:cell")
        return await client.get_node(ua.NodeId("Cell/State/CurrentState", ns)).read_value()


def test_signed_endpoints_with_a_certificate_made_on_first_start(
    opcua_config, cell, users, tmp_path
):
    config = opcua_config.model_copy(
        update={"security": ["Basic256Sha256_Sign", "Basic256Sha256_SignAndEncrypt"]}
    )
    server = OpcuaServer(config, cell, users)
    server.start()
    try:
        pki = config.pki
        assert (pki / "server_cert.der").is_file()
        assert stat.S_IMODE((pki / "server_key.pem").stat().st_mode) == 0o600

        async def scenario():
            key, cert = await _client_cert(tmp_path)
            endpoints = await Client(config.endpoint).connect_and_get_server_endpoints()
            modes = {e.SecurityMode for e in endpoints}
            assert ua.MessageSecurityMode.None_ not in modes  # None only when the config says so
            with pytest.raises(Exception):  # noqa: B017 - not trusted yet: the channel is refused
                await _secure_read(
                    config.endpoint, key, cert, ua.MessageSecurityMode.SignAndEncrypt
                )
            with pytest.raises(Exception):  # noqa: B017 - no unsecured endpoint at all
                async with connect(config.endpoint, "plc", PASSWORDS["plc"]):
                    pass
            shutil.copy(cert, pki / "trusted" / cert.name)
            return key, cert

        key, cert = asyncio.run(scenario())
        server.stop()
        server = OpcuaServer(config, cell, users)  # the trust list is read at start
        server.start()
        for mode in (ua.MessageSecurityMode.Sign, ua.MessageSecurityMode.SignAndEncrypt):
            assert asyncio.run(_secure_read(config.endpoint, key, cert, mode)) == "Idle"
    finally:
        server.stop()


def test_anonymous_refused_by_config_and_a_wrong_password_logged(opcua_config, cell, users, caplog):
    server = OpcuaServer(opcua_config.model_copy(update={"anonymous": "refuse"}), cell, users)
    server.start()
    try:

        async def scenario():
            with pytest.raises(Exception):  # noqa: B017
                async with connect(server.endpoint):
                    pass
            with pytest.raises(Exception):  # noqa: B017
                async with connect(server.endpoint, "plc", "not-the-password"):
                    pass
            async with connect(server.endpoint, "plc", PASSWORDS["plc"]) as c:
                assert await c.read("State/CurrentState") == "Idle"

        with caplog.at_level(logging.WARNING):
            asyncio.run(scenario())
    finally:
        server.stop()
    assert "login of 'plc' failed (wrong password)" in caplog.text


def test_failed_logins_lock_a_name_out_then_let_it_in(users):
    now = [0.0]
    gate = LoginGate(users, clock=lambda: now[0])
    for _ in range(MAX_FAILURES):
        assert gate.login("plc", "wrong") is None
    assert gate.login("plc", PASSWORDS["plc"]) is None  # locked out, even with the password
    assert gate.login("eng", PASSWORDS["eng"]) is RemoteRole.ENGINEER  # others are not
    now[0] += LOCKOUT_S + 1
    assert gate.login("plc", PASSWORDS["plc"]) is RemoteRole.OPERATOR


def test_the_users_file_is_private_and_holds_no_password(users):
    assert stat.S_IMODE(users.path.stat().st_mode) == 0o600
    text = users.path.read_text()
    assert all(pw not in text for pw in PASSWORDS.values())
    data = json.loads(text)
    assert data["users"]["plc"]["kdf"] == "scrypt" and data["users"]["plc"]["role"] == "operator"
    with pytest.raises(UsersError, match="at least 8"):
        users.add("x", RemoteRole.VIEWER, "short")
    with pytest.raises(UsersError, match="user name"):
        users.add("a b/c", RemoteRole.VIEWER, "long-enough-pw")
    users.path.write_text("{not json")
    with pytest.raises(UsersError, match="cannot be read"):
        UsersFile(users.path).load()
