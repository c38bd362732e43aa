"""A Dynamixel PRO bus emulator on a real pseudo-terminal: :class:`ServoBusEmulator`.

The emulator holds the master side of a pty (``os.openpty``, raw mode); clients (this plugin's driver, the
official ``dynamixel_sdk``, ``hilrt dxl scan``) open :attr:`ServoBusEmulator.path`, the slave device, exactly
as they would open ``/dev/ttyUSB0``. One thread reads instruction packets and answers as a daisy chain of
legacy PRO servos would: PING, READ, WRITE, SYNC_READ, SYNC_WRITE, BULK_READ, BULK_WRITE and REBOOT, with the
status errors a servo gives (Data Limit Error for a goal outside the position limits, Access Error for an
EEPROM write with torque on, Data Range Error past the table, Instruction Error for anything else) and no
reply at all to a bad CRC or to a packet whose body is not byte-stuffed.

Faithful points: replies are *scheduled* (Return Delay Time, then the reply's wire time at the line's baud,
each servo of a SYNC/BULK read after the previous one), and the thread keeps reading the bus meanwhile; an
instruction that arrives while replies are still due is counted in ``collisions`` (on RS-485 it would collide).
The line's baud is what the client set on the pty (``termios``); a servo whose Baud Rate register differs
sees nothing (``baud_mismatches``), so a scan at the wrong rate finds nobody. A hardware error drops the
torque and sets the Alert bit in every status until REBOOT.

How a servo moves is a :class:`~hilrt_dynamixel.servo_model.ServoModel` (default: first order with time
constant ``tau``); pass ``model_factory`` to drive the servos from something else (a physics engine).

Known simplifications: no indirect addresses, no REG_WRITE/ACTION/FACTORY_RESET (Instruction Error), and a
partial packet is dropped after ``packet_timeout`` (default 50 ms, not the servos' 1.5 ms: a thread on a shared
host can be descheduled longer than that between two reads of one packet).
"""

from __future__ import annotations

import contextlib
import fcntl
import heapq
import os
import random
import select
import struct
import termios
import threading
import time
import tty
from collections.abc import Iterable

from hilrt_dynamixel import control_table as ct
from hilrt_dynamixel import protocol as pr
from hilrt_dynamixel.faults import ALL, FaultSpec, parse_fault
from hilrt_dynamixel.servo_model import ModelFactory, ServoCommand, ServoModel, first_order_factory

FIRMWARE = 0x26

RESULT_FAIL, INSTRUCTION_ERROR, CRC_ERROR, DATA_RANGE, DATA_LENGTH, DATA_LIMIT, ACCESS = range(1, 8)

_TCGETS2 = 0x802C542A  # Linux: struct termios2, whose c_ospeed (offset 40) is the numeric baud
_BAUD_CODES = {v: k for k, v in ct.BAUD_RATES.items()}
_GAINS = (586, 594)  # Velocity I .. Position P gain (2 bytes each)
_COMMANDED = (
    (ct.TORQUE_ENABLE[0], ct.TORQUE_ENABLE[0] + 1),
    (_GAINS[0], _GAINS[1] + 2),
    (ct.GOAL_POSITION[0], ct.GOAL_VELOCITY[0] + 4),
    (ct.VELOCITY_LIMIT[0], ct.VELOCITY_LIMIT[0] + 4),
)
"""Address ranges whose write changes what the servo model is told."""


def line_baud(fd: int) -> int | None:
    """The baud the pty's client set (output speed), or None if the platform cannot tell."""
    try:
        buf = fcntl.ioctl(fd, _TCGETS2, bytes(44))
        return int(struct.unpack_from("<I", buf, 40)[0])
    except OSError:
        return None


def open_raw(path: str, baud: int = 3_000_000) -> int:
    """Open a serial device (or pty) raw at ``baud``, as a plain fd (tests, the benchmark's floor)."""
    fd = os.open(path, os.O_RDWR | os.O_NOCTTY)
    tty.setraw(fd)
    attrs = termios.tcgetattr(fd)
    code = getattr(termios, f"B{baud}", None)
    if code is None:
        os.close(fd)
        raise ValueError(f"open_raw: no termios constant for {baud} bps")
    attrs[4] = attrs[5] = code
    termios.tcsetattr(fd, termios.TCSANOW, attrs)
    return fd


class EmulatedServo:
    """One legacy PRO servo: its control table in memory, moved by a :class:`ServoModel`.

    Args:
        dxl_id: bus id. model: model number (:data:`~hilrt_dynamixel.control_table.MODELS`).
        position: initial present position, pulses. tau: time constant of the default model, s.
        baud: Baud Rate register value as bps. motion: the model (default first order with ``tau``).
    """

    def __init__(
        self,
        dxl_id: int,
        model: int,
        position: int = 0,
        tau: float = 0.02,
        baud: int = 3_000_000,
        motion: ServoModel | None = None,
    ) -> None:
        self.id = dxl_id
        self.model = ct.model_info(model)
        self.mem = bytearray(ct.TABLE_SIZE)
        m = self.model
        self._put(ct.MODEL_NUMBER, m.number)
        self._put(ct.FIRMWARE_VERSION, FIRMWARE)
        self._put(ct.ID, dxl_id)
        self._put(ct.BAUD_RATE, _BAUD_CODES[baud])
        self._put(ct.RETURN_DELAY_TIME, 250)
        self._put(ct.OPERATING_MODE, 3)
        self._put((17, 4), 50)  # Moving Threshold
        self._put(ct.VELOCITY_LIMIT, m.velocity_limit)
        self._put(ct.MAX_POSITION_LIMIT, m.position_limit)
        self._put(ct.MIN_POSITION_LIMIT, -m.position_limit)
        self._put(ct.TORQUE_LIMIT, m.torque_limit)
        self._put(ct.STATUS_RETURN_LEVEL, 2)
        self._put(ct.GOAL_POSITION, int(position))
        q0 = float(m.pulse_to_rad(position))
        self.motion: ServoModel = motion or first_order_factory(tau)(dxl_id, m, q0)
        self._tell()
        self.update()

    # -- memory ---------------------------------------------------------------------------------------------
    def _put(self, item: tuple[int, int], value: int) -> None:
        addr, size = item
        fmt = {1: "<B", 2: "<h" if value < 0 else "<H", 4: "<i"}[size]
        self.mem[addr : addr + size] = struct.pack(fmt, value)

    def get(self, item: tuple[int, int]) -> int:
        addr, size = item
        fmt = {1: "<B", 2: "<H", 4: "<i"}[size]
        return int(struct.unpack_from(fmt, self.mem, addr)[0])

    @property
    def torque(self) -> bool:
        return self.mem[ct.TORQUE_ENABLE[0]] != 0

    @property
    def baud(self) -> int:
        return ct.BAUD_RATES.get(self.get(ct.BAUD_RATE), 0)

    @property
    def hardware_error(self) -> int:
        return self.get(ct.HARDWARE_ERROR_STATUS)

    # -- the model seam -------------------------------------------------------------------------------------
    def _v_cap(self) -> float:
        """Speed cap in rad/s: Goal Velocity if set (and below the limit), else Velocity Limit."""
        limit = self.get(ct.VELOCITY_LIMIT)
        goal_v = abs(self.get(ct.GOAL_VELOCITY))
        raw = goal_v if 0 < goal_v < limit else limit
        return float(self.model.raw_to_rad_s(max(raw, 1)))

    def _tell(self, t: float | None = None) -> None:
        t = time.monotonic() if t is None else t
        self.motion.command(
            t,
            ServoCommand(
                goal=float(self.model.pulse_to_rad(self.get(ct.GOAL_POSITION))),
                torque=self.torque and not self.hardware_error,
                velocity_cap=self._v_cap(),
                position_p=self.get((594, 2)),
                velocity_p=self.get((588, 2)),
                velocity_i=self.get((586, 2)),
            ),
        )

    def update(self, t: float | None = None) -> None:
        """Ask the model for the present values at wall time ``t`` (default now) and publish them."""
        t = time.monotonic() if t is None else t
        s = self.motion.sample(t)
        m = self.model
        self._put(ct.PRESENT_POSITION, int(m.rad_to_pulse(s.position)))
        raw_v = int(m.rad_s_to_raw(s.velocity))
        self._put(ct.PRESENT_VELOCITY, raw_v)
        cur = round(s.current * 1000.0 / m.current_unit_ma)
        self._put(ct.PRESENT_CURRENT, max(-32768, min(32767, cur)))
        self._put(ct.MOVING, int(abs(raw_v) > self.get((17, 4))))

    @property
    def q(self) -> float:
        """Present position, pulses (after :meth:`update`)."""
        return float(self.get(ct.PRESENT_POSITION))

    # -- instructions ---------------------------------------------------------------------------------------
    def read(self, addr: int, length: int) -> tuple[int, bytes]:
        if addr + length > ct.TABLE_SIZE or length == 0:
            return DATA_RANGE, b""
        self.update()
        return 0, bytes(self.mem[addr : addr + length])

    def write(self, addr: int, data: bytes) -> int:
        end = addr + len(data)
        if not data or end > ct.TABLE_SIZE:
            return DATA_RANGE
        if addr < ct.EEPROM_END and self.torque:
            return ACCESS
        if addr < 7:  # model number / firmware are read-only
            return ACCESS
        g0, gs = ct.GOAL_POSITION
        if addr <= g0 and end >= g0 + gs:
            goal = struct.unpack_from("<i", data, g0 - addr)[0]
            if not self.get(ct.MIN_POSITION_LIMIT) <= goal <= self.get(ct.MAX_POSITION_LIMIT):
                return DATA_LIMIT
        te = ct.TORQUE_ENABLE[0]
        if self.hardware_error and addr <= te < end and data[te - addr]:
            return RESULT_FAIL  # (inferred) torque cannot come back before a REBOOT
        t = time.monotonic()
        self.update(t)
        was_on = self.torque
        self.mem[addr:end] = data
        if not was_on and self.torque:
            # Torque on holds where the servo is (goal := present), so enabling never jumps to a stale goal.
            self._put(ct.GOAL_POSITION, self.get(ct.PRESENT_POSITION))
        if any(addr < hi and end > lo for lo, hi in _COMMANDED):
            self._tell(t)
        return 0

    def reboot(self) -> None:
        self._put(ct.HARDWARE_ERROR_STATUS, 0)
        self.mem[ct.TORQUE_ENABLE[0]] = 0
        self._tell()
        self.update()

    def raise_hardware_error(self, bit: int) -> None:
        """Set Hardware Error Status bit ``bit``: the torque drops (a real servo's shutdown), Alert on."""
        self._put(ct.HARDWARE_ERROR_STATUS, self.hardware_error | (1 << bit))
        self.mem[ct.TORQUE_ENABLE[0]] = 0
        self._tell()

    @property
    def return_delay(self) -> float:
        return self.get(ct.RETURN_DELAY_TIME) * 2e-6

    def status_error(self, err: int) -> int:
        return err | (pr.ALERT if self.hardware_error else 0)


class ServoBusEmulator:
    """A daisy chain of emulated servos behind a pseudo-terminal (see the module docstring).

    Args:
        ids: servo ids on the bus. models: model number per id (default: the Manipulator-H's joints 1..6).
        positions: initial positions, rad, per id (default 0). tau: servo time constant, s.
        return_delay: initial Return Delay Time register (2 µs units; the servos' factory value is 250).
        packet_timeout: gap after which a partial packet is dropped, s.
        baud: the servos' Baud Rate register, bps (a client at another rate gets no reply).
        faults: fault specs (:mod:`hilrt_dynamixel.faults`), strings or parsed. seed: seeds the faults' dice.
        model_factory: builds each servo's :class:`~hilrt_dynamixel.servo_model.ServoModel`.

    Fault injection besides ``faults``/:meth:`inject`: attributes ``silent`` (process instructions, never
    reply), ``dead`` (ignore everything), ``corrupt_replies`` (flip the CRC of that many following replies),
    ``reply_delay`` (s, once per instruction, on top of Return Delay Time: a slow or congested link).

    Counters: ``packets`` (instructions parsed), ``crc_errors``, ``unstuffed``, ``baud_mismatches``,
    ``collisions`` (an instruction arrived while replies were still due), ``replies``, ``dropped``,
    ``noise_bytes``; ``torque_off_at``: ``time.perf_counter()`` of each torque-off instruction received.

    Use as a context manager, or :meth:`start` / :meth:`stop`.
    """

    def __init__(
        self,
        ids: Iterable[int] = (1, 2, 3, 4, 5, 6),
        models: Iterable[int] | None = None,
        positions: Iterable[float] | None = None,
        tau: float = 0.02,
        return_delay: int = 0,
        packet_timeout: float = 0.05,
        baud: int = 3_000_000,
        faults: Iterable[str | FaultSpec] = (),
        seed: int = 0,
        model_factory: ModelFactory | None = None,
    ) -> None:
        ids = list(ids)
        models = list(models) if models is not None else list(ct.MANIPULATOR_H_MODELS[: len(ids)])
        if len(models) != len(ids):
            raise ValueError("one model number per id")
        if baud not in _BAUD_CODES:
            raise ValueError(f"{baud} bps is not a Dynamixel PRO rate")
        qs = list(positions) if positions is not None else [0.0] * len(ids)
        factory = model_factory or first_order_factory(tau)
        self.servos: dict[int, EmulatedServo] = {}
        for i, m, q in zip(ids, models, qs, strict=True):
            info = ct.model_info(m)
            p = int(info.rad_to_pulse(q))
            motion = factory(i, info, float(info.pulse_to_rad(p)))
            s = EmulatedServo(i, m, p, tau, baud, motion)
            s._put(ct.RETURN_DELAY_TIME, return_delay)
            self.servos[i] = s
        self.packet_timeout = packet_timeout
        self.silent = False
        self.dead = False
        self.corrupt_replies = 0
        self.reply_delay = 0.0
        self.packets = 0
        self.crc_errors = 0
        self.unstuffed = 0
        self.baud_mismatches = 0
        self.collisions = 0
        self.replies = 0
        self.dropped = 0
        self.noise_bytes = 0
        self.torque_off_at: list[float] = []
        self.lock = threading.Lock()
        self._rng = random.Random(seed)
        self._faults: list[FaultSpec] = []
        self._armed: list[tuple[float, FaultSpec]] = []  # (monotonic start, spec), not yet active
        self._t_start = time.monotonic()
        self._outbox: list[tuple[float, int, bytes]] = []  # heap of (due monotonic, seq, bytes)
        self._seq = 0
        self._wire_free = 0.0  # monotonic time the line is free again after the scheduled replies
        self._next_noise = float("inf")
        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)
        self.path = os.ttyname(self._slave)
        self._wake_r, self._wake_w = os.pipe()
        self._thread: threading.Thread | None = None
        self._stop = False
        for f in faults:
            self.inject(f)

    # -- lifecycle ------------------------------------------------------------------------------------------
    def start(self) -> ServoBusEmulator:
        if self._thread is None:
            self._t_start = time.monotonic()
            with self.lock:
                self._armed = [(self._t_start + f.after, f) for _, f in self._armed]
            self._thread = threading.Thread(target=self._run, name=f"dxl-emulator {self.path}", daemon=True)
            self._thread.start()
        return self

    def stop(self) -> None:
        self._stop = True
        if self._thread is not None:
            os.write(self._wake_w, b"x")
            self._thread.join(timeout=2.0)
            self._thread = None
        for fd in (self._master, self._slave, self._wake_r, self._wake_w):
            with contextlib.suppress(OSError):  # closing twice (stop after stop) is harmless
                os.close(fd)

    def __enter__(self) -> ServoBusEmulator:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    # -- faults ---------------------------------------------------------------------------------------------
    def inject(self, fault: str | FaultSpec) -> FaultSpec:
        """Add a fault now (``@S`` counts from the emulator's start); returns the parsed spec."""
        spec = parse_fault(fault) if isinstance(fault, str) else fault
        with self.lock:
            self._armed.append((self._t_start + spec.after, spec))
            self._activate(time.monotonic())
        if self._thread is not None:
            os.write(self._wake_w, b"f")
        return spec

    def clear_faults(self) -> None:
        """Remove every fault spec (hardware errors already raised stay until REBOOT)."""
        with self.lock:
            self._faults.clear()
            self._armed.clear()
            self._next_noise = float("inf")

    @property
    def faults(self) -> list[FaultSpec]:
        with self.lock:
            return list(self._faults)

    def _activate(self, now: float) -> None:
        """Move armed faults whose time came into ``_faults`` (lock held)."""
        still = []
        for at, spec in self._armed:
            if at > now:
                still.append((at, spec))
                continue
            self._faults.append(spec)
            if spec.kind == "hwerror" and spec.id in self.servos:
                self.servos[spec.id].raise_hardware_error(spec.bit)
            if spec.kind == "noise":
                self._next_noise = min(self._next_noise, now)
        self._armed = still

    def _fault_dice(self, kind: str) -> bool:
        return any(f.kind == kind and self._rng.random() < f.p for f in self._faults)

    def _late(self, dxl_id: int) -> float:
        return sum(f.ms for f in self._faults if f.kind == "late" and f.id == dxl_id) * 1e-3

    def _is_silent(self, dxl_id: int) -> bool:
        return self.silent or any(f.kind == "silent" and f.id in (dxl_id, ALL) for f in self._faults)

    # -- inspection -----------------------------------------------------------------------------------------
    def positions(self) -> dict[int, float]:
        """Present positions integrated to now, rad."""
        with self.lock:
            out = {}
            for i, s in self.servos.items():
                s.update()
                out[i] = float(s.model.pulse_to_rad(s.q))
            return out

    def goals(self) -> dict[int, float]:
        """Goal Position registers, rad."""
        with self.lock:
            return {i: float(s.model.pulse_to_rad(s.get(ct.GOAL_POSITION))) for i, s in self.servos.items()}

    def torques(self) -> dict[int, bool]:
        with self.lock:
            return {i: s.torque for i, s in self.servos.items()}

    def hardware_errors(self) -> dict[int, int]:
        with self.lock:
            return {i: s.hardware_error for i, s in self.servos.items()}

    def line_baud(self) -> int | None:
        """The baud the client set on the pty."""
        return line_baud(self._slave)

    # -- the bus --------------------------------------------------------------------------------------------
    def _run(self) -> None:
        parser = pr.PacketParser()
        last = time.monotonic()
        while not self._stop:
            now = time.monotonic()
            with self.lock:
                nxt = min(
                    self._outbox[0][0] if self._outbox else now + 0.2,
                    self._next_noise,
                    min((at for at, _ in self._armed), default=now + 0.2),
                )
            wait = nxt - now
            # A reply due within 1 ms is waited for by polling (input still served): a sleeping thread on a
            # loaded host wakes milliseconds late, and Return Delay Time is in microseconds.
            wait = 0.0 if wait < 1e-3 else wait
            try:
                ready, _, _ = select.select([self._master, self._wake_r], [], [], wait)
            except (OSError, ValueError):
                return
            if self._stop:
                return
            if self._wake_r in ready:
                os.read(self._wake_r, 64)
            if self._master in ready:
                try:
                    data = os.read(self._master, 4096)
                except OSError:
                    return
                now = time.monotonic()
                if parser.pending and now - last > self.packet_timeout:
                    parser.reset()
                last = now
                if not self.dead:
                    self._receive(parser.feed(data), now)
            self._flush()

    def _receive(self, packets: list[pr.Packet | pr.CorruptPacket], now: float) -> None:
        baud = self.line_baud()
        for p in packets:
            if isinstance(p, pr.CorruptPacket):
                # A servo drops a bad-CRC or unstuffed packet without a word.
                if p.reason == "stuffing":
                    self.unstuffed += 1
                else:
                    self.crc_errors += 1
                continue
            if p.is_status:
                continue
            self.packets += 1
            if p.instruction == pr.WRITE and p.params == struct.pack("<HB", ct.TORQUE_ENABLE[0], 0):
                self.torque_off_at.append(time.perf_counter())
            with self.lock:
                self._activate(now)
                if self._outbox or self._wire_free > now:
                    self.collisions += 1
                listening = [s for s in self.servos.values() if baud is None or s.baud == baud]
                if len(listening) < len(self.servos):
                    self.baud_mismatches += 1
                replies = self._handle(p, {s.id: s for s in listening})
                self._schedule(replies, now)

    def _schedule(self, replies: list[tuple[EmulatedServo, bytes]], now: float) -> None:
        """Queue replies one after another on the wire: Return Delay, then the packet's wire time (lock held)."""
        baud = self.line_baud() or 3_000_000
        # One instruction's replies follow each other; another's are independent. A slow or congested link
        # (reply_delay) delays the instruction's answer once, not each servo's reply again.
        t = now + self.reply_delay
        for s, reply in replies:
            if self._is_silent(s.id):
                continue
            if self._fault_dice("drop"):
                self.dropped += 1
                continue
            if self._fault_dice("short"):
                pkt = pr.PacketParser().feed(reply)[0]
                assert isinstance(pkt, pr.Packet)
                reply = pr.status(s.id, pkt.error, pkt.data[: len(pkt.data) // 2])
            if self.corrupt_replies > 0 or self._fault_dice("crc"):
                self.corrupt_replies = max(0, self.corrupt_replies - 1)
                reply = reply[:-1] + bytes([reply[-1] ^ 0xFF])
            # Due when its last byte would have arrived: delay, then the bytes at the line's baud.
            t += s.return_delay + self._late(s.id) + len(reply) * 10.0 / baud
            self._seq += 1
            heapq.heappush(self._outbox, (t, self._seq, reply))
        self._wire_free = max(self._wire_free, t)

    def _flush(self) -> None:
        """Write the replies that are due, and the line noise."""
        now = time.monotonic()
        out = bytearray()
        with self.lock:
            self._activate(now)
            while self._outbox and self._outbox[0][0] <= now:
                out += heapq.heappop(self._outbox)[2]
                self.replies += 1
            if self._next_noise <= now:
                rate = sum(f.rate for f in self._faults if f.kind == "noise")
                burst = 0.01  # one burst per 10 ms
                n = max(1, round(rate * burst)) if rate > 0 else 0
                out += bytes(self._rng.getrandbits(8) for _ in range(n))
                self.noise_bytes += n
                self._next_noise = now + burst if rate > 0 else float("inf")
        if out:
            with contextlib.suppress(OSError):  # the client closed the pty: nobody to talk to
                os.write(self._master, bytes(out))

    def _reply_allowed(self, s: EmulatedServo, inst: int) -> bool:
        level = s.get(ct.STATUS_RETURN_LEVEL)
        reads = (pr.READ, pr.SYNC_READ, pr.BULK_READ)
        return inst == pr.PING or level >= 2 or (level == 1 and inst in reads)

    def _handle(self, p: pr.Packet, servos: dict[int, EmulatedServo]) -> list[tuple[EmulatedServo, bytes]]:
        inst, params = p.instruction, p.params
        if inst in (pr.SYNC_READ, pr.SYNC_WRITE, pr.BULK_READ, pr.BULK_WRITE) and p.id != pr.BROADCAST:
            return []
        if inst == pr.SYNC_READ:
            if len(params) < 4:
                return []
            addr, length = struct.unpack_from("<HH", params)
            out = []
            for i in params[4:]:
                s = servos.get(i)
                if s is not None:
                    err, data = s.read(addr, length)
                    out.append((s, pr.status(i, s.status_error(err), data)))
            return out
        if inst == pr.SYNC_WRITE:
            if len(params) < 4:
                return []
            addr, length = struct.unpack_from("<HH", params)
            step = 1 + length
            for k in range(4, len(params) - step + 1, step):
                s = servos.get(params[k])
                if s is not None:
                    s.write(addr, bytes(params[k + 1 : k + step]))
            return []
        if inst == pr.BULK_READ:
            out = []
            for k in range(0, len(params) - 4, 5):
                i, addr, length = struct.unpack_from("<BHH", params, k)
                s = servos.get(i)
                if s is not None:
                    err, data = s.read(addr, length)
                    out.append((s, pr.status(i, s.status_error(err), data)))
            return out
        if inst == pr.BULK_WRITE:
            k = 0
            while k + 5 <= len(params):
                i, addr, length = struct.unpack_from("<BHH", params, k)
                data = bytes(params[k + 5 : k + 5 + length])
                k += 5 + length
                s = servos.get(i)
                if s is not None and len(data) == length:
                    s.write(addr, data)
            return []
        targets = list(servos.values()) if p.id == pr.BROADCAST else [servos.get(p.id)]
        out = []
        for s in targets:
            if s is None:
                continue
            err, data = self._single(s, inst, params)
            # Broadcast: only PING replies (SYNC/BULK reads are handled above).
            if (p.id != pr.BROADCAST or inst == pr.PING) and self._reply_allowed(s, inst):
                out.append((s, pr.status(s.id, s.status_error(err), data)))
        return out

    def _single(self, s: EmulatedServo, inst: int, params: bytes) -> tuple[int, bytes]:
        if inst == pr.PING:
            return 0, struct.pack("<HB", s.get(ct.MODEL_NUMBER), s.get(ct.FIRMWARE_VERSION))
        if inst == pr.READ:
            if len(params) != 4:
                return DATA_LENGTH, b""
            addr, length = struct.unpack("<HH", params)
            return s.read(addr, length)
        if inst == pr.WRITE:
            if len(params) < 3:
                return DATA_LENGTH, b""
            return s.write(struct.unpack_from("<H", params)[0], bytes(params[2:])), b""
        if inst == pr.REBOOT:
            s.reboot()
            return 0, b""
        return INSTRUCTION_ERROR, b""


__all__ = ["EmulatedServo", "ServoBusEmulator", "line_baud", "open_raw"]


def main(argv: list[str] | None = None) -> int:
    """``python -m hilrt_dynamixel.emulator [--ids 1,2,…] [--tau S] [--return-delay N] [--baud B]
    [--fault SPEC …]``: an emulator in its own process; prints the device path, runs until stdin closes or
    SIGTERM (the backend's ``emulator_process``)."""
    import argparse
    import signal
    import sys

    ap = argparse.ArgumentParser(description="Dynamixel PRO servo-bus emulator on a pty")
    ap.add_argument("--ids", default="1,2,3,4,5,6")
    ap.add_argument("--tau", type=float, default=0.02)
    ap.add_argument("--return-delay", type=int, default=250)
    ap.add_argument("--baud", type=int, default=3_000_000)
    ap.add_argument("--fault", action="append", default=[])
    args = ap.parse_args(argv)
    ids = [int(x) for x in args.ids.split(",")]
    done = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: done.set())
    emu = ServoBusEmulator(
        ids, tau=args.tau, return_delay=args.return_delay, baud=args.baud, faults=args.fault
    )
    with emu:
        print(emu.path, flush=True)
        threading.Thread(target=lambda: (sys.stdin.read(), done.set()), daemon=True).start()
        done.wait()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
