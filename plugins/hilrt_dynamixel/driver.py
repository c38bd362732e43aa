"""An asyncio Protocol 2.0 bus driver over pyserial-asyncio: :class:`DynamixelBus`.

One bus is one serial port (one arm's RS-485 chain). Requests are serialised by a lock; each waits for its
status packets with a timeout and is retried ``retries`` times on a timeout or a reply with a bad CRC (both are
counted in :attr:`DynamixelBus.stats`). Instructions without a reply (SYNC_WRITE, broadcast WRITE) are written
and not waited for.

The per-tick traffic of an arm is :meth:`DynamixelBus.exchange`: the SYNC_WRITE of the goals and the SYNC_READ
of present position+velocity go out in one ``write`` and the six replies come back in one wait.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import struct
import time
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field

from hilrt_dynamixel import protocol as pr

log = logging.getLogger("hilrt.dynamixel")


class BusError(RuntimeError):
    """No (valid) reply after the retries. ``str()`` is meant for users."""


class StatusError(RuntimeError):
    """A servo answered with a non-zero error byte."""

    def __init__(self, dxl_id: int, error: int) -> None:
        super().__init__(f"servo {dxl_id}: {pr.describe_error(error)}")
        self.id = dxl_id
        self.error = error


@dataclass
class BusStats:
    """Counters of one bus. ``discarded``: unasked packets dropped before a request. ``durations``: seconds per completed request (kept for the last 10 000)."""

    requests: int = 0
    timeouts: int = 0
    crc_errors: int = 0
    retries: int = 0
    failures: int = 0
    discarded: int = 0
    durations: list[float] = field(default_factory=list)

    def record(self, dt: float) -> None:
        self.durations.append(dt)
        if len(self.durations) > 10_000:
            del self.durations[:5_000]


class _BusProtocol(asyncio.Protocol):
    """Feeds every received byte to one parser; requests wait on :attr:`event` for new packets."""

    def __init__(self) -> None:
        self.parser = pr.PacketParser()
        self.packets: list[pr.Packet | pr.CorruptPacket] = []
        self.event = asyncio.Event()
        self.transport: asyncio.Transport | None = None
        self.lost = False

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        self.transport = transport  # type: ignore[assignment]

    def data_received(self, data: bytes) -> None:
        self.packets += self.parser.feed(data)
        self.event.set()

    def connection_lost(self, exc: Exception | None) -> None:
        self.lost = True
        self.event.set()

    def discard(self) -> int:
        """Drop what arrived unasked (late replies of a timed-out request, noise); returns how many packets."""
        n = len(self.packets)
        self.packets.clear()
        self.parser.reset()
        return n


class DynamixelBus:
    """An open Protocol 2.0 bus (see the module docstring).

    Args:
        port: serial device (``/dev/ttyUSB0``, or an emulator's pty path).
        baud: bit rate (a pty ignores it).
        timeout: how long one attempt waits for its replies, s.
        retries: extra attempts after a timeout or a bad CRC.

    Before each attempt, packets that arrived unasked (a late reply to a timed-out request) are discarded and
    counted in ``stats.discarded``, so they cannot be taken for this request's replies.
    """

    def __init__(self, port: str, baud: int = 3_000_000, timeout: float = 0.01, retries: int = 1) -> None:
        self.port = port
        self.baud = baud
        self.timeout = timeout
        self.retries = retries
        self.stats = BusStats()
        self._proto: _BusProtocol | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self._lock: asyncio.Lock | None = None

    # -- connection -----------------------------------------------------------------------------------------
    @property
    def is_open(self) -> bool:
        return self._proto is not None and self._loop is asyncio.get_running_loop()

    async def open(self) -> None:
        """Open the port on the running loop (again, if it was opened on another loop)."""
        if self.is_open:
            return
        self._drop()
        import serial_asyncio

        loop = asyncio.get_running_loop()
        try:
            transport, proto = await serial_asyncio.create_serial_connection(
                loop, _BusProtocol, self.port, baudrate=self.baud
            )
        except Exception as exc:  # serial.SerialException, FileNotFoundError, PermissionError
            raise BusError(f"cannot open Dynamixel port {self.port}: {exc}") from exc
        # ASYNC_LOW_LATENCY: wanted on an FTDI adapter, refused by a pty; never fatal.
        with contextlib.suppress(Exception):
            transport.serial.set_low_latency_mode(True)  # type: ignore[attr-defined]
        proto.transport = transport  # connection_made may not have run yet
        self._proto = proto
        self._loop = loop
        self._lock = asyncio.Lock()

    @property
    def opened(self) -> bool:
        """Whether a port is held (on any loop)."""
        return self._proto is not None

    def _transport(self) -> asyncio.Transport:
        if self._proto is None or self._proto.transport is None:
            raise BusError(f"Dynamixel port {self.port} is not open")
        return self._proto.transport

    def _drop(self) -> None:
        if self._proto is not None and self._proto.transport is not None:
            with contextlib.suppress(Exception):
                self._proto.transport.abort()  # the old loop may be closed already
        self._proto = None
        self._loop = None

    async def close(self) -> None:
        if self._proto is not None and self._loop is asyncio.get_running_loop():
            with contextlib.suppress(Exception):
                self._transport().close()
            await asyncio.sleep(0)  # let the transport's connection_lost run before the loop goes
            self._proto = None
            self._loop = None
        self._drop()

    # -- requests -------------------------------------------------------------------------------------------
    def send(self, pkt: bytes) -> None:
        """Write an instruction that gets no reply."""
        self._transport().write(pkt)

    def send_now(self, pkt: bytes) -> None:
        """Write straight to the port, outside the event loop (shutdown after the loop closed)."""
        serial = self._transport().serial  # type: ignore[attr-defined]
        serial.write(pkt)
        serial.flush()

    async def request(
        self, pkt: bytes, ids: Sequence[int], what: str = "request", timeout: float | None = None
    ) -> dict[int, pr.Packet]:
        """Write ``pkt`` and wait for one status packet from each of ``ids``; :class:`BusError` on failure.

        ``timeout`` overrides the bus's per-attempt timeout (setup steps are not time-critical)."""
        timeout = self.timeout if timeout is None else timeout
        transport = self._transport()
        proto = self._proto
        assert proto is not None and self._lock is not None
        async with self._lock:
            self.stats.requests += 1
            got: dict[int, pr.Packet] = {}
            for attempt in range(self.retries + 1):
                if attempt:
                    self.stats.retries += 1
                self.stats.discarded += proto.discard()
                t0 = time.perf_counter()
                transport.write(pkt)
                got = {}
                try:
                    corrupt = await asyncio.wait_for(self._collect(proto, ids, got), timeout)
                except TimeoutError:
                    self.stats.timeouts += 1
                    continue
                if corrupt:
                    self.stats.crc_errors += corrupt
                    if len(got) < len(ids):
                        continue
                self.stats.record(time.perf_counter() - t0)
                return got
            self.stats.failures += 1
            missing = [i for i in ids if i not in got]
            raise BusError(
                f"{what} on {self.port}: no valid reply from servo(s) {missing or list(ids)} "
                f"after {self.retries + 1} attempt(s) of {timeout * 1e3:.0f} ms"
            )

    async def _collect(self, proto: _BusProtocol, ids: Sequence[int], got: dict[int, pr.Packet]) -> int:
        want = set(ids)
        corrupt = 0
        while True:
            proto.event.clear()
            for p in proto.packets:
                if isinstance(p, pr.CorruptPacket):
                    corrupt += 1
                    # That servo's reply is lost; stop waiting for it (the request is retried).
                    if p.id in want and p.id not in got:
                        want.discard(p.id)
                elif p.is_status and p.id in want:
                    got[p.id] = p
            proto.packets.clear()
            if not want - got.keys():
                return corrupt
            if proto.lost:
                raise BusError(f"Dynamixel port {self.port} closed")
            await proto.event.wait()

    # -- instructions ---------------------------------------------------------------------------------------
    async def ping(self, dxl_id: int, timeout: float = 0.1, retries: int = 1) -> tuple[int, int] | None:
        """(model number, firmware) or None if nobody answers."""
        saved, self.retries = self.retries, retries
        try:
            p = (await self.request(pr.ping(dxl_id), [dxl_id], "ping", timeout))[dxl_id]
        except BusError:
            return None
        finally:
            self.retries = saved
        model, fw = struct.unpack("<HB", p.data[:3])
        return model, fw

    async def read(
        self, dxl_id: int, item: tuple[int, int], signed: bool = False, timeout: float = 0.1
    ) -> int:
        addr, size = item
        p = (await self.request(pr.read(dxl_id, addr, size), [dxl_id], f"read {addr}", timeout))[dxl_id]
        if p.error & 0x7F:
            raise StatusError(dxl_id, p.error)
        return int.from_bytes(p.data[:size], "little", signed=signed)

    async def write(self, dxl_id: int, item: tuple[int, int], value: int, timeout: float = 0.1) -> int:
        """WRITE with a reply; returns the error byte (Alert may be set), raises :class:`StatusError` on errors."""
        addr, size = item
        data = int(value).to_bytes(size, "little", signed=value < 0)
        p = (await self.request(pr.write(dxl_id, addr, data), [dxl_id], f"write {addr}", timeout))[dxl_id]
        if p.error & 0x7F:
            raise StatusError(dxl_id, p.error)
        return p.error

    def broadcast_write(self, item: tuple[int, int], value: int) -> None:
        addr, size = item
        self.send(pr.write(pr.BROADCAST, addr, int(value).to_bytes(size, "little", signed=value < 0)))

    def sync_write(self, item: tuple[int, int], values: Mapping[int, int]) -> None:
        addr, size = item
        self.send(
            pr.sync_write(
                addr, size, {i: int(v).to_bytes(size, "little", signed=True) for i, v in values.items()}
            )
        )

    async def sync_read(self, addr: int, length: int, ids: Iterable[int]) -> dict[int, pr.Packet]:
        ids = list(ids)
        return await self.request(pr.sync_read(addr, length, ids), ids, "sync read")

    async def exchange(
        self,
        goal: tuple[int, int],
        goals: Mapping[int, int] | None,
        addr: int,
        length: int,
        ids: Sequence[int],
    ) -> dict[int, pr.Packet]:
        """SYNC_WRITE ``goals`` (if any) and SYNC_READ ``length`` bytes at ``addr`` in one transaction."""
        read_pkt = pr.sync_read(addr, length, ids)
        if goals:
            g_addr, g_size = goal
            data = {i: int(v).to_bytes(g_size, "little", signed=True) for i, v in goals.items()}
            read_pkt = pr.sync_write(g_addr, g_size, data) + read_pkt
        return await self.request(read_pkt, list(ids), "sync write+read")


__all__ = ["BusError", "BusStats", "DynamixelBus", "StatusError"]
