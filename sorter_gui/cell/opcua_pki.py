"""The server's security: the endpoints the config allows, a server certificate made on first
start (kept in ``opcua/`` of the user's data folder unless ``[opcua] pki`` says), and a trust
list folder (``trusted/``) of the client certificates accepted on the signed endpoints."""

from __future__ import annotations

import logging
import socket
from pathlib import Path

from asyncua import Server, ua
from asyncua.common.utils import ServiceError
from asyncua.crypto.cert_gen import setup_self_signed_certificate
from asyncua.crypto.truststore import TrustStore
from asyncua.crypto.validator import CertificateValidator, CertificateValidatorOptions
from cryptography import x509
from cryptography.x509.oid import ExtendedKeyUsageOID

from sorter_gui import paths
from sorter_gui.cell.opcua_methods import CellRuleset
from sorter_gui.config import OpcuaConfig

log = logging.getLogger(__name__)
APP_URI = "urn:sorter-gui:cell:server"
POLICIES = {
    "None": ua.SecurityPolicyType.NoSecurity,
    "Basic256Sha256_Sign": ua.SecurityPolicyType.Basic256Sha256_Sign,
    "Basic256Sha256_SignAndEncrypt": ua.SecurityPolicyType.Basic256Sha256_SignAndEncrypt,
}


def pki_dir(config_pki: Path | None) -> Path:
    return config_pki or paths.data_dir() / "opcua"


async def setup_security(server: Server, config: OpcuaConfig, pki: Path | None) -> None:
    tokens: list[type] = [ua.UserNameIdentityToken]
    if config.anonymous == "read":
        tokens.append(ua.AnonymousIdentityToken)
    server.set_identity_tokens(tokens)
    server.set_security_policy(
        [POLICIES[m] for m in config.security], permission_ruleset=CellRuleset()
    )
    await server.set_application_uri(APP_URI)
    if all(m == "None" for m in config.security):
        log.warning('OPC UA: only the unsigned, unencrypted endpoint (opcua.security = ["None"])')
        return
    folder = pki_dir(pki)
    trusted = folder / "trusted"
    trusted.mkdir(parents=True, exist_ok=True)
    key, cert = folder / "server_key.pem", folder / "server_cert.der"
    made = not cert.is_file()
    await setup_self_signed_certificate(
        key,
        cert,
        APP_URI,
        socket.gethostname(),
        [ExtendedKeyUsageOID.SERVER_AUTH, ExtendedKeyUsageOID.CLIENT_AUTH],
        {"commonName": "sorter-gui cell", "organizationName": "sorter-gui"},
    )
    key.chmod(0o600)
    if made:
        log.info("OPC UA: made the server certificate %s", cert)
    await server.load_certificate(str(cert))
    await server.load_private_key(str(key))
    server.set_certificate_validator(await trust_list(trusted))  # type: ignore[arg-type]


async def trust_list(trusted: Path):
    """The client certificates accepted: those in ``trusted`` (none while it is empty); each
    refusal is logged with the folder to put the certificate in."""
    validator = None
    if any(p.is_file() for p in trusted.iterdir()):
        store = TrustStore([trusted], [])
        await store.load()
        validator = CertificateValidator(
            CertificateValidatorOptions.TRUSTED_VALIDATION
            | CertificateValidatorOptions.PEER_CLIENT,
            store,
        )

    async def validate(cert: x509.Certificate, app: ua.ApplicationDescription) -> None:
        try:
            if validator is None:
                raise ServiceError(ua.StatusCodes.BadCertificateUntrusted)
            await validator(cert, app)
        except ServiceError:
            log.warning(
                "OPC UA: the client certificate of %s (%s) refused: it is not in the trust list %s",
                app.ApplicationUri,
                cert.subject.rfc4514_string(),
                trusted,
            )
            raise

    return validate
