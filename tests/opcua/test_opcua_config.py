"""The ``[opcua]`` section: off by default, each bad value one error naming the key."""

from __future__ import annotations

import pytest

from sorter_gui.config import AppConfig, ConfigError, load_app_config


def test_off_by_default_with_signed_endpoints_only():
    config = AppConfig().opcua
    assert not config.enabled
    assert config.endpoint == "opc.tcp://0.0.0.0:4840/sorter"
    assert "None" not in config.security and config.anonymous == "read"


@pytest.mark.parametrize(
    ("text", "key", "expected"),
    [
        ('endpoint = "http://cell:4840"', "opcua.endpoint", "opc.tcp://HOST:PORT/PATH"),
        ('endpoint = "opc.tcp://cell:99999/x"', "opcua.endpoint", "port 1..65535"),
        ('security = ["Basic128"]', "opcua.security.0", "Basic256Sha256_Sign"),
        ("security = []", "opcua.security", "at least 1"),
        ('security = ["None", "None"]', "opcua.security", "each security mode once"),
        ('anonymous = "write"', "opcua.anonymous", "'read' or 'refuse'"),
        ("enabled = 3", "opcua.enabled", "boolean"),
        ("port = 4840", "opcua.port", "Extra inputs"),
    ],
)
def test_bad_values_name_the_key(tmp_path, text, key, expected):
    path = tmp_path / "cell.toml"
    path.write_text(f"[opcua]\n{text}\n")
    with pytest.raises(ConfigError) as err:
        load_app_config(path)
    message = str(err.value)
    assert f"key '{key}'" in message and expected in message and "\n" not in message


def test_relative_paths_are_read_beside_the_config(tmp_path):
    path = tmp_path / "cell.toml"
    path.write_text('[opcua]\nenabled = true\nusers = "users.json"\nrecipes = "recipes"\n')
    config = load_app_config(path).opcua
    assert config.users == tmp_path / "users.json" and config.recipes == tmp_path / "recipes"
