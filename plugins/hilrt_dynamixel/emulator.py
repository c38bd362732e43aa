"""A Dynamixel PRO bus emulator on a real pseudo-terminal: :class:`ServoBusEmulator`.

The emulator holds the master side of a pty (``os.openpty``, raw mode); clients (this plugin's driver, the
official ``dynamixel_sdk``, ``hilrt dxl scan``) open :attr:`ServoBusEmulator.path`, the slave device, exactly
as they would open ``/dev/ttyUSB0``. A thread reads instruction packets and answers as a daisy chain of legacy
PRO servos would: PING, READ, WRITE, SYNC_READ, SYNC_WRITE and REBOOT, with the status errors a servo gives
(Data Limit Error for a goal outside the position limits, Access Error for an EEPROM write with torque on, Data
Range Error past the table, Instruction Error for anything else) and no reply at all to a bad CRC.

Each servo is a first-order position servo integrated on wall time: the present position approaches Goal
Position with time constant ``tau``, never faster than Goal Velocity (or Velocity Limit when that is 0).

Known simplifications: no current/torque model (Present Current reads 0), no indirect addresses, no
REG_WRITE/ACTION/BULK_*/FACTORY_RESET (Instruction Error), baud rate is whatever the pty does (instant), and a
partial packet is dropped after ``packet_timeout`` (default 50 ms, not the servos' 1.5 ms: a thread on a shared
host can be descheduled longer than that between two reads of one packet).
"""

from __future__ import annotations

import contextlib
import os
import select
import struct
import threading
import time
import tty
from collections.abc import Iterable

import numpy as np

from hilrt.runtime.ideal_arm import first_order_step
from hilrt_dynamixel import control_table as ct
from hilrt_dynamixel import protocol as pr

FIRMWARE = 0x26

RESULT_FAIL, INSTRUCTION_ERROR, CRC_ERROR, DATA_RANGE, DATA_LENGTH, DATA_LIMIT, ACCESS = range(1, 8)


class EmulatedServo:
    """One legacy PRO servo: its control table in memory and a first-order motion model.

    Args:
        dxl_id: bus id. model: model number (:data:`~hilrt_dynamixel.control_table.MODELS`).
        position: initial present position, pulses. tau: servo time constant, s.
    """

    def __init__(self, dxl_id: int, model: int, position: int = 0, tau: float = 0.02) -> None:
        self.id = dxl_id
        self.model = ct.model_info(model)
        self.tau = tau
        self.mem = bytearray(ct.TABLE_SIZE)
        m = self.model
        self._put(ct.MODEL_NUMBER, m.number)
        self._put(ct.FIRMWARE_VERSION, FIRMWARE)
        self._put(ct.ID, dxl_id)
        self._put(ct.BAUD_RATE, 3)
        self._put(ct.RETURN_DELAY_TIME, 250)
        self._put(ct.OPERATING_MODE, 3)
        self._put(ct.VELOCITY_LIMIT, m.velocity_limit)
        self._put(ct.MAX_POSITION_LIMIT, m.position_limit)
        self._put(ct.MIN_POSITION_LIMIT, -m.position_limit)
        self._put(ct.TORQUE_LIMIT, m.torque_limit)
        self._put(ct.STATUS_RETURN_LEVEL, 2)
        self.q = float(position)
        self.qd = 0.0
        self._t = time.monotonic()
        self._put(ct.GOAL_POSITION, int(position))
        self._publish()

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

    # -- motion ---------------------------------------------------------------------------------------------
    def _v_max(self) -> float:
        """Speed cap in pulses/s: Goal Velocity if set (and below the limit), else Velocity Limit."""
        limit = self.get(ct.VELOCITY_LIMIT)
        goal_v = abs(self.get(ct.GOAL_VELOCITY))
        raw = goal_v if 0 < goal_v < limit else limit
        return max(raw, 1) * self.model.velocity_unit_rpm / 60.0 * self.model.pulses_per_rev

    def update(self, t: float | None = None) -> None:
        """Integrate the motion to wall time ``t`` (default now) and refresh the present-value registers."""
        t = time.monotonic() if t is None else t
        dt = t - self._t
        if dt <= 0.0:
            return
        self._t = t
        if self.torque and not self.get(ct.HARDWARE_ERROR_STATUS):
            goal = np.array([float(self.get(ct.GOAL_POSITION))])
            q, qd = first_order_step(np.array([self.q]), goal, dt, self.tau, np.array([self._v_max()]))
            self.q, self.qd = float(q[0]), float(qd[0])
        else:
            self.qd = 0.0
        self._publish()

    def _publish(self) -> None:
        self._put(ct.PRESENT_POSITION, round(self.q))
        raw_v = self.qd * 60.0 / (self.model.velocity_unit_rpm * self.model.pulses_per_rev)
        self._put(ct.PRESENT_VELOCITY, round(raw_v))
        self._put(ct.MOVING, int(abs(raw_v) > self.get((17, 4))))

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
        self.update()
        was_on = self.torque
        self.mem[addr:end] = data
        if not was_on and self.torque:
            # Torque on holds where the servo is (goal := present), so enabling never jumps to a stale goal.
            self._put(ct.GOAL_POSITION, round(self.q))
        return 0

    def reboot(self) -> None:
        self._put(ct.HARDWARE_ERROR_STATUS, 0)
        self.mem[ct.TORQUE_ENABLE[0]] = 0
        self.update()

    @property
    def return_delay(self) -> float:
        return self.get(ct.RETURN_DELAY_TIME) * 2e-6

    def status_error(self, err: int) -> int:
        return err | (pr.ALERT if self.get(ct.HARDWARE_ERROR_STATUS) else 0)


class ServoBusEmulator:
    """A daisy chain of emulated servos behind a pseudo-terminal (see the module docstring).

    Args:
        ids: servo ids on the bus. models: model number per id (default: the Manipulator-H's joints 1..6).
        positions: initial positions, rad, per id (default 0). tau: servo time constant, s.
        return_delay: initial Return Delay Time register (2 µs units; the servos' factory value is 250).
        packet_timeout: gap after which a partial packet is dropped, s.

    Fault injection: ``silent`` (process instructions, never reply), ``dead`` (ignore everything),
    ``corrupt_replies`` (flip the CRC of that many following replies), ``reply_delay`` (s, on top of Return
    Delay Time: a slow or congested bus).

    Counters: ``packets`` (instructions parsed), ``crc_errors``, ``replies``.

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
    ) -> None:
        ids = list(ids)
        models = list(models) if models is not None else list(ct.MANIPULATOR_H_MODELS[: len(ids)])
        if len(models) != len(ids):
            raise ValueError("one model number per id")
        qs = list(positions) if positions is not None else [0.0] * len(ids)
        self.servos: dict[int, EmulatedServo] = {}
        for i, m, q in zip(ids, models, qs, strict=True):
            s = EmulatedServo(i, m, int(ct.model_info(m).rad_to_pulse(q)), tau)
            s._put(ct.RETURN_DELAY_TIME, return_delay)
            self.servos[i] = s
        self.packet_timeout = packet_timeout
        self.silent = False
        self.dead = False
        self.corrupt_replies = 0
        self.reply_delay = 0.0
        self.packets = 0
        self.crc_errors = 0
        self.replies = 0
        self.lock = threading.Lock()
        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)
        self.path = os.ttyname(self._slave)
        self._wake_r, self._wake_w = os.pipe()
        self._thread: threading.Thread | None = None
        self._stop = False

    # -- lifecycle ------------------------------------------------------------------------------------------
    def start(self) -> ServoBusEmulator:
        if self._thread is None:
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
            with contextlib.suppress(OSError):
                os.close(fd)

    def __enter__(self) -> ServoBusEmulator:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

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

    # -- the bus --------------------------------------------------------------------------------------------
    def _run(self) -> None:
        parser = pr.PacketParser()
        last = time.monotonic()
        while not self._stop:
            try:
                ready, _, _ = select.select([self._master, self._wake_r], [], [], 0.2)
            except (OSError, ValueError):
                return
            if self._stop:
                return
            if self._master not in ready:
                continue
            try:
                data = os.read(self._master, 4096)
            except OSError:
                return
            now = time.monotonic()
            if parser.pending and now - last > self.packet_timeout:
                parser.reset()
            last = now
            if self.dead:
                continue
            for p in parser.feed(data):
                if isinstance(p, pr.CorruptPacket):
                    self.crc_errors += 1  # a servo drops a bad-CRC packet without a word
                    continue
                self.packets += 1
                with self.lock:
                    replies = self._handle(p)
                for delay, reply in replies:
                    self._send(delay, reply)

    def _send(self, delay: float, reply: bytes) -> None:
        if self.silent:
            return
        if self.corrupt_replies > 0:
            self.corrupt_replies -= 1
            reply = reply[:-1] + bytes([reply[-1] ^ 0xFF])
        if self.reply_delay > 0:
            time.sleep(self.reply_delay)
        if delay > 0:
            t_end = time.perf_counter() + delay
            while time.perf_counter() < t_end:
                pass
        os.write(self._master, reply)
        self.replies += 1

    def _reply_allowed(self, s: EmulatedServo, inst: int) -> bool:
        level = s.get(ct.STATUS_RETURN_LEVEL)
        return inst == pr.PING or level >= 2 or (level == 1 and inst in (pr.READ, pr.SYNC_READ))

    def _handle(self, p: pr.Packet) -> list[tuple[float, bytes]]:
        inst, params = p.instruction, p.params
        if p.is_status:
            return []
        if inst == pr.SYNC_READ:
            if p.id != pr.BROADCAST or len(params) < 4:
                return []
            addr, length = struct.unpack_from("<HH", params)
            out = []
            for i in params[4:]:
                s = self.servos.get(i)
                if s is not None:
                    err, data = s.read(addr, length)
                    out.append((s.return_delay, pr.status(i, s.status_error(err), data)))
            return out
        if inst == pr.SYNC_WRITE:
            if p.id != pr.BROADCAST or len(params) < 4:
                return []
            addr, length = struct.unpack_from("<HH", params)
            step = 1 + length
            for k in range(4, len(params) - step + 1, step):
                s = self.servos.get(params[k])
                if s is not None:
                    s.write(addr, bytes(params[k + 1 : k + step]))
            return []
        targets = list(self.servos.values()) if p.id == pr.BROADCAST else [self.servos.get(p.id)]
        out = []
        for s in targets:
            if s is None:
                continue
            err, data = self._single(s, inst, params)
            # Broadcast: only PING replies (SYNC/BULK reads are handled above).
            if (p.id != pr.BROADCAST or inst == pr.PING) and self._reply_allowed(s, inst):
                out.append((s.return_delay, pr.status(s.id, s.status_error(err), data)))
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


__all__ = ["EmulatedServo", "ServoBusEmulator"]


def main(argv: list[str] | None = None) -> int:
    """``python -m hilrt_dynamixel.emulator [--ids 1,2,…] [--tau S] [--return-delay N]``: an emulator in its own
    process; prints the device path, runs until stdin closes or SIGTERM (the backend's ``emulator_process``)."""
    import argparse
    import signal
    import sys

    ap = argparse.ArgumentParser(description="Dynamixel PRO servo-bus emulator on a pty")
    ap.add_argument("--ids", default="1,2,3,4,5,6")
    ap.add_argument("--tau", type=float, default=0.02)
    ap.add_argument("--return-delay", type=int, default=250)
    args = ap.parse_args(argv)
    ids = [int(x) for x in args.ids.split(",")]
    done = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: done.set())
    with ServoBusEmulator(ids, tau=args.tau, return_delay=args.return_delay) as emu:
        print(emu.path, flush=True)
        threading.Thread(target=lambda: (sys.stdin.read(), done.set()), daemon=True).start()
        done.wait()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
