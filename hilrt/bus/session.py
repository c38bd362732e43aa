"""One Zenoh session per process, opened from :class:`hilrt.config.BusConfig`, that never hangs the exit.

Topology (deterministic, no router needed): the hub (the run's or robot's main process) is a peer that listens
on ``bus.listen`` (``tcp/127.0.0.1:7447``) and, with ``bus.certs``, on the mutual-TLS ``bus.tls_listen``;
every other process (evaluator workers, cameras, monitors, recorders) is a client connecting to it.
Multicast scouting and gossip are off unless configured.

Zenoh runs its callbacks on non-daemon threads, and a session still open at interpreter exit hangs the
process, so :meth:`BusSession.close` undeclares everything and closes in a helper thread with a timeout, and
every open session is also closed by a hook that runs before Python joins non-daemon threads. Zenoh's
threads do not survive ``fork()``: open sessions in the child, or use the ``spawn`` start method.

>>> from hilrt.config.schema import BusConfig
>>> bus = BusSession.open(BusConfig(listen=["tcp/127.0.0.1:17447"]), role="runner")  # doctest: +SKIP
>>> bus.put("hilrt/basketbot/vision/ball", msg)  # doctest: +SKIP
>>> bus.close()  # doctest: +SKIP
"""

from __future__ import annotations

import atexit
import contextlib
import logging
import os
import socket
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import orjson
import zenoh

from hilrt.bus import codec, keys
from hilrt.bus.auth import LOCAL_LINK, command_acl, local_estop_path, tls_transport
from hilrt.config.schema import BusConfig

log = logging.getLogger(__name__)

HUB_ROLES = frozenset({"runner", "robot", "hub", "replay"})
"""Roles that listen (the process others connect to) unless told otherwise."""

_OPEN: set[BusSession] = set()
_OPEN_LOCK = threading.Lock()
_HOOKED = False
_SHARED: BusSession | None = None


class BusError(RuntimeError):
    """The bus could not be opened or used (message says why and what to try)."""


_EXIT_LOCK = threading.Lock()


def _close_all() -> None:
    with _EXIT_LOCK:  # the exit thread and atexit may both get here
        with _OPEN_LOCK:
            sessions = list(_OPEN)
        for s in sessions:
            s._refs = 1  # exiting: close shared sessions too
            s.close(timeout=1.0)


def _forget_after_fork() -> None:
    # Zenoh's threads do not survive fork(): a child must neither use nor close its parent's sessions.
    global _SHARED, _HOOKED
    _OPEN.clear()
    _SHARED = None
    _HOOKED = False  # the exit thread did not survive the fork either


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_forget_after_fork)


def _install_exit_hook() -> None:
    global _HOOKED
    if _HOOKED:
        return
    _HOOKED = True
    # Sessions must close before the interpreter joins non-daemon threads (a thread blocked on a Zenoh callback
    # or query would keep the process alive); plain atexit runs after that join, too late. The main thread
    # finishes first, so a daemon thread waiting for it closes the sessions at the start of shutdown, beside
    # the join. atexit stays as the fallback for exits that do not finish the main thread normally.
    threading.Thread(target=_close_when_main_ends, name="hilrt-bus-exit", daemon=True).start()
    atexit.register(_close_all)


def _close_when_main_ends() -> None:
    threading.main_thread().join()
    _close_all()


def _client_endpoint(listen: str) -> str:
    """Where a local client reaches a listen endpoint (``tcp/0.0.0.0:7447`` → ``tcp/127.0.0.1:7447``)."""
    proto, _, addr = listen.partition("/")
    host, _, port = addr.rpartition(":")
    if host in ("0.0.0.0", "[::]", "::", ""):
        host = "127.0.0.1"
    return f"{proto}/{host}:{port}"


def zenoh_config_dict(
    cfg: BusConfig,
    *,
    hub: bool,
    listen: list[str] | None = None,
    connect: list[str] | None = None,
    certs: Path | None = None,
    identity: str | None = None,
) -> dict[str, Any]:
    """The Zenoh configuration (as a dict for ``Config.from_json5``) of one process.

    ``hub``: listen and enforce the command access rule; otherwise a client of ``connect`` (default: the
    hub's endpoints derived from ``cfg``). ``identity="operator"`` with ``certs`` connects over mutual TLS,
    the only way commands are accepted.
    """
    certs = certs if certs is not None else cfg.certs
    d: dict[str, Any] = {
        "scouting": {
            "multicast": {"enabled": bool(cfg.multicast_scouting)},
            "gossip": {"enabled": False},
        },
        # a put right after open can be lost either way; waiting for declarations stalls ~10 % of opens
        "open": {"return_conditions": {"declares": False}},
    }
    if cfg.namespace:
        d["namespace"] = cfg.namespace
    if hub:
        lst = list(listen if listen is not None else cfg.listen)
        if certs is not None:
            lst += list(cfg.tls_listen)
            d["transport"] = tls_transport(certs, "hub")
        sock = local_estop_path(cfg)
        if sock is not None:
            lst.append(f"{LOCAL_LINK}/{sock}")
        d.update(mode=cfg.mode if cfg.mode != "client" else "peer", listen={"endpoints": lst})
        d["connect"] = {"endpoints": list(connect if connect is not None else cfg.connect)}
        d["access_control"] = command_acl(tls_commands=certs is not None)
    else:
        sock = local_estop_path(cfg, hub=False)
        if identity == "local" and sock is not None:
            eps = [f"{LOCAL_LINK}/{sock}"]
        elif connect:
            eps = list(connect)
        elif cfg.connect:
            eps = list(cfg.connect)
        elif identity == "operator" and certs is not None:
            eps = [_client_endpoint(e) for e in cfg.tls_listen]
        else:
            eps = [_client_endpoint(e) for e in cfg.listen]
        if identity == "operator" and certs is not None:
            d["transport"] = tls_transport(certs, "operator")
        d.update(
            mode="client",
            listen={"endpoints": []},
            connect={"endpoints": eps, "timeout_ms": int(cfg.connect_timeout * 1000)},
        )
    return d


def _clear_stale_socket(path: Path) -> None:
    """Remove the socket file of a hub that is gone (nothing accepts on it), so this hub can listen there."""
    if not path.exists():
        return
    probe = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    try:
        probe.connect(str(path))
    except OSError:
        with contextlib.suppress(FileNotFoundError):  # another hub may have removed it meanwhile
            path.unlink()
    finally:
        probe.close()


class BusSession:
    """A process's Zenoh session plus everything declared on it (closed together).

    Use :meth:`shared` (one per process, refcounted) or :meth:`open` (always a new one); ``role`` names the component (``runner``, ``worker``, ``monitor`` …) and decides whether
    this process is the hub. Publishing helpers encode :mod:`hilrt.bus.codec` messages and set the encoding.
    """

    def __init__(self, z: zenoh.Session, cfg: BusConfig, role: str, hub: bool, endpoints: list[str]) -> None:
        self.zenoh = z
        self.cfg = cfg
        self.role = role
        self.hub = hub
        self.endpoints = endpoints
        self.instance = keys.sanitize_chunk(f"{socket.gethostname()}-{os.getpid()}")
        self.pid = os.getpid()
        self._entities: list[Any] = []
        self._lock = threading.Lock()
        self._closed = False
        self._refs = 1
        with _OPEN_LOCK:
            _OPEN.add(self)

    # -- opening and closing --------------------------------------------------------------------------
    @classmethod
    def open(
        cls,
        cfg: BusConfig | None = None,
        role: str = "runner",
        *,
        hub: bool | None = None,
        listen: list[str] | None = None,
        connect: list[str] | None = None,
        certs: Path | None = None,
        identity: str | None = None,
        fallback_to_client: bool = True,
    ) -> BusSession:
        """Open the session of this process.

        A hub whose listen port is taken (another run on this machine) joins that hub as a client instead
        when ``fallback_to_client``; the access rule is then the other hub's.
        """
        cfg = cfg or BusConfig()
        _install_exit_hook()
        is_hub = (role in HUB_ROLES) if hub is None else hub
        if is_hub and connect and listen == []:
            is_hub = False
        d = zenoh_config_dict(cfg, hub=is_hub, listen=listen, connect=connect, certs=certs, identity=identity)
        sock = local_estop_path(cfg) if is_hub else None
        if sock is not None:
            _clear_stale_socket(sock)
        try:
            z = zenoh.open(zenoh.Config.from_json5(orjson.dumps(d).decode()))
        except zenoh.ZError as exc:
            taken = "ddress already in use" in str(exc) or "Can not create a new listener" in str(exc)
            if is_hub and fallback_to_client and taken:
                log.info("bus: %s is taken, joining that hub as a client", d["listen"]["endpoints"])
                eps = [_client_endpoint(e) for e in d["listen"]["endpoints"] if e.startswith("tcp/")]
                return cls.open(cfg, role, hub=False, connect=eps, certs=certs, identity=identity)
            where = d["listen"]["endpoints"] if is_hub else d["connect"]["endpoints"]
            verb = "listen on" if is_hub else "connect to"
            raise BusError(f"cannot {verb} {', '.join(where)}: {str(exc).split(' at ')[0]}") from None
        eps = d["listen"]["endpoints"] if is_hub else d["connect"]["endpoints"]
        if sock is not None and sock.exists():
            os.chmod(sock, 0o600)  # the local e-stop: this user's processes only
        log.debug("bus: %s session (%s) on %s", role, "hub" if is_hub else "client", eps)
        return cls(z, cfg, role, is_hub, eps)

    @classmethod
    def shared(cls, cfg: BusConfig | None = None, role: str = "runner", **kw: Any) -> BusSession:
        """This process's session: the shared one if it is open (whatever its role), else a new one opened
        with these arguments. Each call must be matched by one :meth:`close`; the last one closes it.

        This keeps one Zenoh session per process when, e.g., the runner and an inline evaluator's runtime
        both publish.
        """
        global _SHARED
        with _OPEN_LOCK:
            s = _SHARED
            if s is not None and not s._closed and s.pid == os.getpid():
                s._refs += 1
                return s
        s = cls.open(cfg, role, **kw)
        with _OPEN_LOCK:
            _SHARED = s
        return s

    @property
    def closed(self) -> bool:
        return self._closed

    def close(self, timeout: float = 2.0) -> None:
        """Undeclare everything and close the session; returns within about ``timeout`` seconds.

        In a child forked after the session was opened this does nothing: the session belongs to the parent.
        """
        if os.getpid() != self.pid:
            return
        with self._lock:
            if self._closed:
                return
            if self._refs > 1:  # a shared session: others still use it
                self._refs -= 1
                return
            self._closed = True
            entities, self._entities = self._entities, []
        with _OPEN_LOCK:
            _OPEN.discard(self)

        def _do() -> None:
            for e in reversed(entities):
                with contextlib.suppress(zenoh.ZError):  # already undeclared (Zenoh: "Undeclared …")
                    e.undeclare()
            try:
                self.zenoh.close()
            except Exception as exc:
                log.debug("bus: close: %s", exc)

        t = threading.Thread(target=_do, name="hilrt-bus-close", daemon=True)
        t.start()
        t.join(timeout)
        if t.is_alive():
            log.warning("bus: closing the Zenoh session took more than %.1f s; leaving it behind", timeout)

    def __enter__(self) -> BusSession:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _check_open(self) -> None:
        if self._closed:
            raise BusError("bus session is closed")

    def _keep(self, entity: Any) -> Any:
        with self._lock:
            if self._closed:
                try:
                    entity.undeclare()
                finally:
                    raise BusError("bus session is closed")
            self._entities.append(entity)
        return entity

    def forget(self, entity: Any) -> None:
        """Undeclare one entity made by this session (subscriber, queryable, token, publisher)."""
        with self._lock:
            if entity in self._entities:
                self._entities.remove(entity)
        with contextlib.suppress(zenoh.ZError):  # already undeclared (Zenoh: "Undeclared …")
            entity.undeclare()

    # -- publishing ------------------------------------------------------------------------------------
    def put(self, key: str, msg: dict[str, Any], *, drop: bool = True, express: bool = False) -> None:
        """Publish one message. ``drop=True`` (telemetry): never blocks, drops under congestion; ``False``
        (commands): blocks until sent, so call it from a thread, not the control loop."""
        self.zenoh.put(
            key,
            codec.encode(msg),
            encoding=codec.encoding_for(msg["kind"]),
            congestion_control=zenoh.CongestionControl.DROP if drop else zenoh.CongestionControl.BLOCK,
            express=express,
        )

    def publisher(
        self, key: str, kind: str, *, drop: bool = True, express: bool = False, priority: Any = None
    ) -> Publisher:
        """A declared publisher for a key that is published often (joint states)."""
        self._check_open()
        p = self.zenoh.declare_publisher(
            key,
            encoding=codec.encoding_for(kind),
            congestion_control=zenoh.CongestionControl.DROP if drop else zenoh.CongestionControl.BLOCK,
            express=express,
            priority=priority,
        )
        return Publisher(self._keep(p), key)

    # -- subscribing and querying ----------------------------------------------------------------------
    def subscribe_raw(self, key: str, callback: Callable[[zenoh.Sample], None]) -> Any:
        """A subscriber whose callback gets Zenoh samples on a Zenoh thread (keep it short)."""
        self._check_open()
        return self._keep(self.zenoh.declare_subscriber(key, callback))

    def subscribe(
        self, key: str, callback: Callable[[str, dict[str, Any]], None], *, kind: str | None = None
    ) -> Any:
        """A subscriber whose callback gets ``(key, message)`` for well-formed messages (of ``kind``, if
        given) on a Zenoh thread; others are logged and skipped. Filter by kind when the callback reads
        kind-specific fields: a ``put`` on a wildcard key such as ``hilrt/**`` reaches every subscriber."""

        def _cb(sample: zenoh.Sample) -> None:
            k = str(sample.key_expr)
            try:
                msg = codec.decode(sample.payload.to_bytes(), kind=kind)
            except codec.PayloadError as exc:
                log.debug("bus: skipping %s: %s", k, exc)
                return
            callback(k, msg)

        return self.subscribe_raw(key, _cb)

    def queryable(self, key: str, provider: Callable[[], dict[str, Any] | None]) -> Any:
        """Answer ``get`` on ``key`` with ``provider()`` (None: no reply yet); errors become ``reply_err``."""

        self._check_open()

        def _cb(query: zenoh.Query) -> None:
            with query:
                try:
                    msg = provider()
                except Exception as exc:
                    query.reply_err(str(exc).encode())
                    return
                if msg is not None:
                    query.reply(key, codec.encode(msg), encoding=codec.encoding_for(msg["kind"]))

        return self._keep(self.zenoh.declare_queryable(key, _cb))

    def get(self, selector: str, timeout: float = 1.0) -> list[tuple[str, dict[str, Any]]]:
        """Query and collect well-formed replies (blocking: from asyncio, call it with ``asyncio.to_thread``)."""
        out: list[tuple[str, dict[str, Any]]] = []
        for reply in self.zenoh.get(selector, timeout=timeout):
            ok = reply.ok
            if ok is None:
                continue
            try:
                out.append((str(ok.key_expr), codec.decode(ok.payload.to_bytes())))
            except codec.PayloadError as exc:
                log.debug("bus: bad reply on %s: %s", ok.key_expr, exc)
        return out

    # -- liveliness ------------------------------------------------------------------------------------
    def token(self, robot: str, component: str, instance: str | None = None) -> Any:
        """Declare that ``component`` is running here (vanishes when this session closes or dies)."""
        self._check_open()
        key = keys.alive(robot, component, instance or self.instance)
        return self._keep(self.zenoh.liveliness().declare_token(key))

    def wait_for_subscribers(self, publisher: Publisher, timeout: float = 2.0) -> bool:
        """Block until someone subscribes to the publisher's key (True) or ``timeout`` passes (False)."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if publisher.zenoh.matching_status.matching:
                return True
            time.sleep(0.01)
        return False


class Publisher:
    """A declared Zenoh publisher that takes messages (dicts)."""

    __slots__ = ("key", "zenoh")

    def __init__(self, z: Any, key: str) -> None:
        self.zenoh = z
        self.key = key

    def put(self, msg: dict[str, Any]) -> None:
        self.zenoh.put(codec.encode(msg))

    def put_bytes(self, data: bytes) -> None:
        self.zenoh.put(data)
