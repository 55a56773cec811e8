"""The ``[opcua]`` section: the cell's OPC UA server for the line (off unless enabled)."""

from __future__ import annotations

from pathlib import Path
from typing import Literal
from urllib.parse import urlparse

from pydantic import Field, field_validator

from sorter_gui.config.loading import StrictModel

SecurityMode = Literal["None", "Basic256Sha256_Sign", "Basic256Sha256_SignAndEncrypt"]
SECURE_MODES: tuple[SecurityMode, ...] = (
    "Basic256Sha256_Sign",
    "Basic256Sha256_SignAndEncrypt",
)


class OpcuaConfig(StrictModel):
    enabled: bool = Field(False, description="serve the cell over OPC UA")
    endpoint: str = Field(
        "opc.tcp://0.0.0.0:4840/sorter", description="opc.tcp://HOST:PORT/PATH to listen on"
    )
    security: list[SecurityMode] = Field(
        default_factory=lambda: list(SECURE_MODES),
        min_length=1,
        description='the endpoints offered; "None" (no signing, no encryption) only if listed',
    )
    anonymous: Literal["read", "refuse"] = Field(
        "read", description="anonymous sessions: read only, or refused"
    )
    users: Path | None = Field(
        None, description="users file (unset: opcua-users.json in the user's config folder)"
    )
    recipes: Path | None = Field(
        None, description="folder of recipe TOML files for SelectRecipe (unset: none)"
    )
    pki: Path | None = Field(
        None, description="server certificate and trust list folder (unset: the data folder)"
    )

    @field_validator("endpoint")
    @classmethod
    def _endpoint(cls, value: str) -> str:
        url = urlparse(value)
        try:
            port = url.port
        except ValueError:
            port = None
        if url.scheme != "opc.tcp" or not url.hostname or port is None or not 0 < port < 65536:
            raise ValueError("expected opc.tcp://HOST:PORT/PATH with a port 1..65535")
        return value

    @field_validator("security")
    @classmethod
    def _no_repeats(cls, value: list[SecurityMode]) -> list[SecurityMode]:
        if len(set(value)) != len(value):
            raise ValueError("each security mode once")
        return value
