"""Helpers for tests that open Zenoh sessions: free loopback ports, never the default 7447."""

from __future__ import annotations

import socket
from pathlib import Path

from hilrt.config.schema import BusConfig


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def test_bus_config(certs: Path | None = None, **kw: object) -> BusConfig:
    """A BusConfig on free loopback ports (plain TCP and, with ``certs``, mutual TLS)."""
    return BusConfig(
        listen=[f"tcp/127.0.0.1:{free_port()}"],
        tls_listen=[f"tls/127.0.0.1:{free_port()}"],
        certs=certs,
        connect_timeout=2.0,
        **kw,
    )


test_bus_config.__test__ = False  # type: ignore[attr-defined]  # not a pytest test
