"""An asyncio Protocol 2.0 bus driver over pyserial-asyncio: :class:`DynamixelBus`.

One bus is one serial port (one arm's RS-485 chain), half duplex: **every** transmission — requests, SYNC_WRITE,
broadcast WRITE — takes the bus's lock, so nothing is sent while replies are still arriving. Each request waits
for its status packets with a timeout and is retried ``retries`` times on a timeout, a bad CRC or a reply that
does not fit (all counted in :attr:`DynamixelBus.stats`).

A reply is accepted only by the request waiting for it: from one of the ids it asked, once per id, with the data
length that request expects (a status carries no instruction code, so id + length is what tells a PING's reply
from a READ's). Anything else — a late reply of a timed-out or cancelled request, noise, a short reply — is
discarded and counted (``stats.discarded``); a short or malformed reply is therefore a failed attempt, never an
exception from ``struct``.

:meth:`DynamixelBus.torque_off` jumps the queue: requests waiting for the bus are dropped
(:class:`PreemptedError`), the one in flight is abandoned, the broadcast Torque Enable 0 is written at once, and
then confirmed by reading Torque Enable back from every servo (re-sent to the ones still on); the latency from the
triggering event to the bytes written is recorded in ``stats.torque_off_latency``.

The per-tick traffic of an arm is :meth:`DynamixelBus.exchange`: the SYNC_WRITE of the goals and the SYNC_READ
of present position+velocity go out in one ``write`` and the six replies come back in one wait.
"""

from __future__ import annotations

import asyncio
import logging
import struct
import time
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field

from hilrt.dropped import logged
from hilrt_dynamixel import control_table as ct
from hilrt_dynamixel import protocol as pr

log = logging.getLogger("hilrt.dynamixel")


class BusError(RuntimeError):
    """No (valid) reply after the retries. ``str()`` is meant for users."""

    fault_kind = "bus"  # how a failed rollout names it (hilrt.learn.episode)


class PreemptedError(BusError):
    """A request dropped (or abandoned in flight) because a torque-off took the bus."""


class StatusError(RuntimeError):
    """A servo answered with a non-zero error byte."""

    fault_kind = "servo_status"

    def __init__(self, dxl_id: int, error: int) -> None:
        super().__init__(f"servo {dxl_id}: {pr.describe_error(error)}")
        self.id = dxl_id
        self.error = error


@dataclass
class BusStats:
    """Counters of one bus.

    ``discarded``: packets no request was waiting for (unasked ids, repeats, wrong data length, late replies)
    dropped. ``preempted``: requests dropped for a torque-off. ``durations``: seconds per completed request (the
    last 10 000). ``torque_off_latency``: seconds from each torque-off's event to its bytes written.
    """

    requests: int = 0
    timeouts: int = 0
    crc_errors: int = 0
    retries: int = 0
    failures: int = 0
    discarded: int = 0
    preempted: int = 0
    durations: list[float] = field(default_factory=list)
    torque_off_latency: list[float] = field(default_factory=list)

    def record(self, dt: float) -> None:
        self.durations.append(dt)
        if len(self.durations) > 10_000:
            del self.durations[:5_000]


@dataclass(frozen=True)
class TorqueOff:
    """The outcome of :meth:`DynamixelBus.torque_off`.

    Attributes:
        latency: event → torque-off bytes written, s. confirmed: ids that read back Torque Enable 0.
        unconfirmed: ids still on or not answering after the attempts. sent: how many torque-off packets.
    """

    latency: float
    confirmed: tuple[int, ...]
    unconfirmed: tuple[int, ...]
    sent: int = 1

    @property
    def ok(self) -> bool:
        return not self.unconfirmed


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
        baud: bit rate (the emulator answers only at its servos' rate, as real servos do).
        timeout: how long one attempt waits for its replies, s.
        retries: extra attempts after a timeout, a bad CRC or a reply that does not fit.

    Before each attempt, packets that arrived unasked (a late reply to a timed-out request) are discarded and
    counted in ``stats.discarded``; during it, only replies that fit the request are taken (module docstring).
    A late reply of the *same* id and length as the waiting request cannot be told apart (status packets carry
    no sequence number).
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
        self._gen = 0  # bumped by torque_off: requests queued under an older value are dropped
        self._waiter: asyncio.Future[int] | None = None  # the in-flight request's wait for replies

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
        try:
            transport.serial.set_low_latency_mode(True)  # type: ignore[attr-defined]
        except (
            Exception
        ) as exc:  # expected on a pty; on an FTDI adapter set the latency timer to 1 ms instead
            log.debug("%s: ASYNC_LOW_LATENCY refused (%s)", self.port, exc)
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
            with logged(log, "dynamixel: dropping a port's transport", logging.DEBUG):
                self._proto.transport.abort()  # the old loop may be closed already
        self._proto = None
        self._loop = None

    async def close(self) -> None:
        if self._proto is not None and self._loop is asyncio.get_running_loop():
            with logged(log, "dynamixel: closing the port", logging.DEBUG):
                self._transport().close()
            await asyncio.sleep(0)  # let the transport's connection_lost run before the loop goes
            self._proto = None
            self._loop = None
        self._drop()

    # -- requests -------------------------------------------------------------------------------------------
    def _check_turn(self, gen: int, what: str) -> None:
        if self._gen != gen:
            self.stats.preempted += 1
            raise PreemptedError(f"{what} on {self.port}: dropped for a torque-off")

    async def send(self, pkt: bytes, what: str = "write") -> None:
        """Write an instruction that gets no reply, when the bus is free (never over arriving replies)."""
        self._transport()
        assert self._lock is not None
        gen = self._gen
        async with self._lock:
            self._check_turn(gen, what)
            self._transport().write(pkt)

    def send_now(self, pkt: bytes) -> None:
        """Write straight to the port, outside the event loop (shutdown after the loop closed)."""
        serial = self._transport().serial  # type: ignore[attr-defined]
        serial.write(pkt)
        serial.flush()

    async def request(
        self,
        pkt: bytes,
        ids: Sequence[int],
        what: str = "request",
        timeout: float | None = None,
        lengths: int | Mapping[int, int] | None = None,
        partial: bool = False,
    ) -> dict[int, pr.Packet]:
        """Write ``pkt`` and wait for one status packet from each of ``ids``; :class:`BusError` on failure.

        ``lengths``: the data length each reply must have (one for all, or per id; None: any). ``timeout``
        overrides the bus's per-attempt timeout (setup steps are not time-critical). With ``partial``, return
        what arrived after the last attempt instead of raising."""
        timeout = self.timeout if timeout is None else timeout
        self._transport()
        proto = self._proto
        assert proto is not None and self._lock is not None
        expect = dict.fromkeys(ids, lengths) if lengths is None or isinstance(lengths, int) else dict(lengths)
        gen = self._gen
        async with self._lock:
            self._check_turn(gen, what)
            self.stats.requests += 1
            got: dict[int, pr.Packet] = {}
            why: dict[int, str] = {}
            for attempt in range(self.retries + 1):
                if attempt:
                    self.stats.retries += 1
                self.stats.discarded += proto.discard()
                t0 = time.perf_counter()
                self._transport().write(pkt)
                got = {}
                waiter = asyncio.ensure_future(self._collect(proto, expect, got, why))
                self._waiter = waiter
                try:
                    await asyncio.wait({waiter}, timeout=timeout)
                finally:
                    self._waiter = None
                    if not waiter.done() and not waiter.get_loop().is_closed():
                        waiter.cancel()
                self._check_turn(gen, what)
                if not waiter.done() or waiter.cancelled():
                    self.stats.timeouts += 1
                    continue
                corrupt = waiter.result()  # BusError if the port closed
                if corrupt:
                    self.stats.crc_errors += corrupt
                    if len(got) < len(ids):
                        continue
                self.stats.record(time.perf_counter() - t0)
                return got
            self.stats.failures += 1
            if partial:
                return got
            missing = [i for i in ids if i not in got]
            detail = "; ".join(f"servo {i}: {why[i]}" for i in missing if i in why)
            raise BusError(
                f"{what} on {self.port}: no valid reply from servo(s) {missing or list(ids)} "
                f"after {self.retries + 1} attempt(s) of {timeout * 1e3:.0f} ms"
                + (f" ({detail})" if detail else "")
            )

    async def _collect(
        self,
        proto: _BusProtocol,
        expect: Mapping[int, int | None],
        got: dict[int, pr.Packet],
        why: dict[int, str],
    ) -> int:
        want = set(expect)
        corrupt = 0
        while True:
            proto.event.clear()
            for p in proto.packets:
                if isinstance(p, pr.CorruptPacket):
                    corrupt += 1
                    why[p.id] = "bad CRC" if p.reason == "crc" else "packet not byte-stuffed"
                    # That servo's reply is lost; stop waiting for it (the request is retried).
                    if p.id in want and p.id not in got:
                        want.discard(p.id)
                    continue
                n = expect.get(p.id) if p.is_status else None
                # A servo that reports an error (Data Range, Access, …) sends no data.
                fits = n is None or len(p.data) == n or (p.error & 0x7F != 0 and not p.data)
                if p.is_status and p.id in want and p.id not in got and fits:
                    got[p.id] = p
                else:
                    self.stats.discarded += 1
                    if p.is_status and p.id in want and p.id not in got:
                        why[p.id] = f"a reply of {len(p.data)} data bytes, expected {n}"
            proto.packets.clear()
            if not want - got.keys():
                return corrupt
            if proto.lost:
                raise BusError(f"Dynamixel port {self.port} closed")
            await proto.event.wait()

    async def torque_off(
        self,
        ids: Sequence[int],
        t_event: float | None = None,
        attempts: int = 3,
        timeout: float | None = None,
    ) -> TorqueOff:
        """Torque off every servo now, ahead of anything queued, and confirm it (see the module docstring).

        ``t_event``: ``time.perf_counter()`` of the event that asked for it (default: now)."""
        t_event = time.perf_counter() if t_event is None else t_event
        transport = self._transport()
        self._gen += 1  # drops every request waiting for the bus
        if self._waiter is not None:
            self._waiter.cancel()  # the request in flight gives up its wait
        pkt = pr.write(pr.BROADCAST, ct.TORQUE_ENABLE[0], b"\x00")
        transport.write(pkt)
        latency = time.perf_counter() - t_event
        self.stats.torque_off_latency.append(latency)
        pending, confirmed, sent = list(ids), [], 1
        timeout = max(self.timeout, 0.02) if timeout is None else timeout
        for attempt in range(attempts):
            try:
                got = await self.request(
                    pr.sync_read(ct.TORQUE_ENABLE[0], 1, pending),
                    pending,
                    "torque-off check",
                    timeout,
                    1,
                    True,
                )
            except PreemptedError:  # another torque-off took over; it confirms
                continue
            confirmed += [i for i in pending if i in got and got[i].data == b"\x00"]
            pending = [i for i in pending if i not in confirmed]
            if not pending:
                break
            if attempt + 1 < attempts:
                await self.send(pkt, "torque off")
                sent += 1
        if pending:
            log.error(
                "TORQUE OFF NOT CONFIRMED on %s: servo(s) %s still on or not answering after %d torque-off "
                "packet(s); cut the power",
                self.port,
                pending,
                sent,
            )
        return TorqueOff(latency, tuple(confirmed), tuple(pending), sent)

    # -- instructions ---------------------------------------------------------------------------------------
    async def ping(self, dxl_id: int, timeout: float = 0.1, retries: int = 1) -> tuple[int, int] | None:
        """(model number, firmware) or None if nobody answers."""
        saved, self.retries = self.retries, retries
        try:
            p = (await self.request(pr.ping(dxl_id), [dxl_id], "ping", timeout, 3))[dxl_id]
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
        p = (await self.request(pr.read(dxl_id, addr, size), [dxl_id], f"read {addr}", timeout, size))[dxl_id]
        if p.error & 0x7F:
            raise StatusError(dxl_id, p.error)
        return int.from_bytes(p.data[:size], "little", signed=signed)

    async def write(self, dxl_id: int, item: tuple[int, int], value: int, timeout: float = 0.1) -> int:
        """WRITE with a reply; returns the error byte (Alert may be set), raises :class:`StatusError` on errors."""
        addr, size = item
        data = int(value).to_bytes(size, "little", signed=value < 0)
        p = (await self.request(pr.write(dxl_id, addr, data), [dxl_id], f"write {addr}", timeout, 0))[dxl_id]
        if p.error & 0x7F:
            raise StatusError(dxl_id, p.error)
        return p.error

    async def broadcast_write(self, item: tuple[int, int], value: int) -> None:
        addr, size = item
        data = int(value).to_bytes(size, "little", signed=value < 0)
        await self.send(pr.write(pr.BROADCAST, addr, data), f"broadcast write {addr}")

    async def sync_write(self, item: tuple[int, int], values: Mapping[int, int]) -> None:
        addr, size = item
        data = {i: int(v).to_bytes(size, "little", signed=True) for i, v in values.items()}
        await self.send(pr.sync_write(addr, size, data), "sync write")

    async def sync_read(self, addr: int, length: int, ids: Iterable[int]) -> dict[int, pr.Packet]:
        ids = list(ids)
        return await self.request(pr.sync_read(addr, length, ids), ids, "sync read", lengths=length)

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
        return await self.request(read_pkt, list(ids), "sync write+read", lengths=length)


__all__ = ["BusError", "BusStats", "DynamixelBus", "PreemptedError", "StatusError", "TorqueOff"]
