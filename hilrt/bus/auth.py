"""Who may command a robot: TLS client certificates plus a Zenoh access-control rule on the hub.

The hub (the run's or robot's main process) listens on plain TCP for telemetry, which anyone who can reach
the port may read, and, when a certificate directory is configured, on a TLS endpoint that demands a client
certificate signed by the rig's own CA (mutual TLS). Its access-control rule drops every ``put``/``delete``
on ``hilrt/*/cmd/**`` that arrives over any link other than TLS, so commands count only from sessions that
proved who they are; without certificates no remote session can command at all. Zenoh's user/password
authentication was not used because a hub that has it refuses every session without credentials, which
would make the read-only monitor impossible (verified with eclipse-zenoh 1.10).

Certificates: ``hilrt bus certs --out DIR`` (with ``cryptography``) writes ``ca.pem``/``ca.key`` (keep the key private),
``hub.pem``/``hub.key`` (the hub's server certificate, valid for localhost, 127.0.0.1 and any ``--host``),
and ``operator.pem``/``operator.key`` (the credential a monitor needs to send commands).
"""

from __future__ import annotations

import datetime
import ipaddress
import os
from pathlib import Path
from typing import Any

from cryptography import x509
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

CERT_FILES = ("ca.pem", "hub.pem", "hub.key", "operator.pem", "operator.key")
PLAIN_LINKS = ["tcp", "udp", "ws", "quic", "unixsock-stream", "unixpipe", "serial", "vsock"]
"""Link protocols on which a remote session has not proved an identity."""


class CertError(RuntimeError):
    """A certificate directory that cannot be used."""


def check_certs(certs: Path, identity: str) -> dict[str, Path]:
    """Paths of the CA and of ``identity``'s certificate and key ("hub" or "operator"), or CertError."""
    certs = Path(certs).expanduser()
    paths = {"ca": certs / "ca.pem", "cert": certs / f"{identity}.pem", "key": certs / f"{identity}.key"}
    missing = [str(p) for p in paths.values() if not p.is_file()]
    if missing:
        raise CertError(
            f"certificate directory {certs} lacks {', '.join(missing)} (create one with `hilrt bus certs --out DIR`)"
        )
    return paths


def tls_transport(certs: Path, identity: str) -> dict[str, Any]:
    """The ``transport.link.tls`` section for the hub (``identity="hub"``) or a commanding client."""
    p = check_certs(certs, identity)
    tls: dict[str, Any] = {"root_ca_certificate": str(p["ca"]), "enable_mtls": True}
    if identity == "hub":
        tls.update(listen_certificate=str(p["cert"]), listen_private_key=str(p["key"]))
    else:
        tls.update(connect_certificate=str(p["cert"]), connect_private_key=str(p["key"]))
    return {"link": {"tls": tls}}


LOCAL_LINK = "unixsock-stream"
"""The link of the hub's local e-stop socket: only processes on this machine that may open the socket file
(mode 0600: the user who runs the robot) can reach it."""


def command_acl(tls_commands: bool) -> dict[str, Any]:
    """Access control for the hub: commands are refused unless they came over mutual TLS, except the
    e-stop from a session on the hub's local socket (:data:`LOCAL_LINK`; docs/bus.md, "Threat model").

    Deny rules are checked on ingress only, so the hub still forwards an accepted command to the arm
    processes connected over TCP. Deny wins over allow in Zenoh's rules, so the local socket gets its own
    subject with a rule that names every verb but ``estop``.
    """
    from hilrt.bus.keys import COMMAND_VERBS

    remote = [p for p in PLAIN_LINKS if p != LOCAL_LINK] + ([] if tls_commands else ["tls"])
    deny = {"messages": ["put", "delete"], "flows": ["ingress"], "permission": "deny"}
    return {
        "enabled": True,
        "default_permission": "allow",
        "rules": [
            {"id": "no_unauthenticated_commands", **deny, "key_exprs": ["hilrt/*/cmd/**"]},
            {
                "id": "local_estop_only",
                **deny,
                # every verb but estop, and anything below a verb ("**" may be empty, so not cmd/*/**)
                "key_exprs": [f"hilrt/*/cmd/{v}" for v in COMMAND_VERBS if v != "estop"]
                + ["hilrt/*/cmd/*/*/**"],
            },
        ],
        "subjects": [
            {"id": "unauthenticated_links", "link_protocols": remote},
            {"id": "local_socket", "link_protocols": [LOCAL_LINK]},
        ],
        "policies": [
            {
                "id": "commands",
                "rules": ["no_unauthenticated_commands"],
                "subjects": ["unauthenticated_links"],
            },
            {"id": "local_estop", "rules": ["local_estop_only"], "subjects": ["local_socket"]},
        ],
    }


def local_estop_path(cfg: Any, hub: bool = True) -> Path | None:
    """The hub's local e-stop socket for a :class:`~hilrt.config.schema.BusConfig` (None when off).

    ``estop_socket: auto`` is ``<tmp>/hilrt-estop-<port>.sock`` after the hub's first TCP listen port (for a
    client, ``hub=False``: the port it connects to), so two hubs on one machine get two sockets and a client
    finds the one of the hub it would connect to."""
    import tempfile

    v = getattr(cfg, "estop_socket", None)
    if not v:
        return None
    if v != "auto":
        return Path(v).expanduser()
    listen, connect = list(getattr(cfg, "listen", []) or []), list(getattr(cfg, "connect", []) or [])
    eps = listen + connect if hub else connect + listen
    port = next((e.rsplit(":", 1)[-1] for e in eps if e.startswith("tcp/") and ":" in e), "7447")
    return Path(tempfile.gettempdir()) / f"hilrt-estop-{port}.sock"


def _write_private(path: Path, data: bytes) -> None:
    """Write a private key readable by its owner only, from the first byte (no window at 0644)."""
    path.unlink(missing_ok=True)
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    with os.fdopen(fd, "wb") as f:
        f.write(data)


def _key() -> ec.EllipticCurvePrivateKey:
    return ec.generate_private_key(ec.SECP256R1())


def _pem_key(key: ec.EllipticCurvePrivateKey) -> bytes:
    return key.private_bytes(
        serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8, serialization.NoEncryption()
    )


def _san(hosts: list[str]) -> x509.SubjectAlternativeName:
    names: list[x509.GeneralName] = [
        x509.DNSName("localhost"),
        x509.IPAddress(ipaddress.ip_address("127.0.0.1")),
    ]
    for h in hosts:
        try:
            names.append(x509.IPAddress(ipaddress.ip_address(h)))
        except ValueError:
            names.append(x509.DNSName(h))
    return x509.SubjectAlternativeName(names)


def generate_certs(
    out: Path, hosts: list[str] | None = None, days: int = 825, force: bool = False
) -> list[Path]:
    """Create a CA, a hub certificate (for localhost, 127.0.0.1 and ``hosts``) and an operator certificate.

    Returns the files written (P-256 keys, SHA-256 signatures; keys 0600). Refuses to overwrite unless ``force``.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    if not force and any((out / f).exists() for f in CERT_FILES):
        raise CertError(f"{out} already holds certificates (use --force to replace them)")
    now = datetime.datetime.now(datetime.UTC)
    start, end = now - datetime.timedelta(minutes=5), now + datetime.timedelta(days=days)
    ca_key = _key()
    ca_name = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, "hilrt-ca")])
    ca = (
        x509.CertificateBuilder()
        .subject_name(ca_name)
        .issuer_name(ca_name)
        .public_key(ca_key.public_key())
        .serial_number(x509.random_serial_number())
        .not_valid_before(start)
        .not_valid_after(end)
        .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
        .add_extension(
            x509.KeyUsage(False, False, False, False, False, True, True, False, False), critical=True
        )
        .add_extension(x509.SubjectKeyIdentifier.from_public_key(ca_key.public_key()), critical=False)
        .sign(ca_key, hashes.SHA256())
    )
    _write_private(out / "ca.key", _pem_key(ca_key))
    (out / "ca.pem").write_bytes(ca.public_bytes(serialization.Encoding.PEM))
    for name, usage in (
        ("hub", ExtendedKeyUsageOID.SERVER_AUTH),
        ("operator", ExtendedKeyUsageOID.CLIENT_AUTH),
    ):
        key = _key()
        cert = (
            x509.CertificateBuilder()
            .subject_name(x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, f"hilrt-{name}")]))
            .issuer_name(ca_name)
            .public_key(key.public_key())
            .serial_number(x509.random_serial_number())
            .not_valid_before(start)
            .not_valid_after(end)
            .add_extension(_san(hosts or []), critical=False)
            .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
            .add_extension(x509.ExtendedKeyUsage([usage]), critical=False)
            .add_extension(
                x509.AuthorityKeyIdentifier.from_issuer_public_key(ca_key.public_key()), critical=False
            )
            .sign(ca_key, hashes.SHA256())
        )
        _write_private(out / f"{name}.key", _pem_key(key))
        (out / f"{name}.pem").write_bytes(cert.public_bytes(serialization.Encoding.PEM))
    return [out / f for f in ("ca.pem", "ca.key", *CERT_FILES[1:])]
