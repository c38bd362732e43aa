"""Emulator faithfulness over a real pty: BULK_READ/WRITE, stuffing, baud rate, scheduled (non-blocking)
replies, hardware errors, named faults, and the per-servo model seam."""

from __future__ import annotations

import os
import select
import struct
import time

import pytest

from hilrt_dynamixel import control_table as ct
from hilrt_dynamixel import protocol as pr
from hilrt_dynamixel.emulator import ServoBusEmulator, open_raw
from hilrt_dynamixel.faults import FaultSpecError, parse_fault
from hilrt_dynamixel.servo_model import ServoCommand, ServoSample


def _transact(fd: int, pkt: bytes, n: int = 1, timeout: float = 5.0) -> list[pr.Packet]:
    os.write(fd, pkt)
    parser, out = pr.PacketParser(), []
    end = time.monotonic() + timeout
    while len(out) < n:
        left = end - time.monotonic()
        if left <= 0 or not select.select([fd], [], [], left)[0]:
            break
        out += [p for p in parser.feed(os.read(fd, 4096)) if isinstance(p, pr.Packet)]
    return out


def test_bulk_read_and_bulk_write() -> None:
    with ServoBusEmulator() as emu:
        fd = open_raw(emu.path)
        try:
            writes = [(2, ct.RETURN_DELAY_TIME[0], b"\x07"), (5, ct.RETURN_DELAY_TIME[0], b"\x03")]
            _transact(fd, pr.bulk_write(writes), 0, 0.05)
            items = [(1, *ct.MODEL_NUMBER), (2, *ct.RETURN_DELAY_TIME), (6, *ct.PRESENT_POSITION)]
            replies = _transact(fd, pr.bulk_read(items), 3)
        finally:
            os.close(fd)
    assert [p.id for p in replies] == [1, 2, 6]
    assert struct.unpack("<H", replies[0].data)[0] == 54024
    assert replies[1].data == b"\x07" and len(replies[2].data) == 4
    assert emu.servos[5].return_delay == 3 * 2e-6


def test_an_unstuffed_packet_is_rejected_like_a_real_servo() -> None:
    # Goal Position 0x00FDFFFF has the bytes FF FF FD 00: a correct client stuffs an FD after FF FF FD.
    goal = struct.pack("<i", 0x00FDFFFF)
    stuffed = pr.write(1, ct.GOAL_POSITION[0], goal)
    body = bytes([pr.WRITE]) + struct.pack("<H", ct.GOAL_POSITION[0]) + goal
    head = pr.HEADER + struct.pack("<BH", 1, len(body) + 2)
    raw = head + body + struct.pack("<H", pr.crc16(head + body))  # valid CRC, no stuffing
    with ServoBusEmulator() as emu:
        fd = open_raw(emu.path)
        try:
            assert _transact(fd, raw, timeout=0.1) == []
            assert emu.unstuffed == 1 and emu.packets == 0
            (p,) = _transact(fd, stuffed)  # the same write, stuffed: accepted (Data Limit: outside ±250961)
            assert pr.describe_error(p.error) == "Data Limit Error"
        finally:
            os.close(fd)


def test_a_scan_at_the_wrong_baud_finds_nothing() -> None:
    with ServoBusEmulator(baud=3_000_000) as emu:
        fd = open_raw(emu.path, 57600)
        try:
            assert _transact(fd, pr.ping(1), timeout=0.1) == []
            assert emu.baud_mismatches == 1 and emu.line_baud() == 57600
        finally:
            os.close(fd)
        fd = open_raw(emu.path, 3_000_000)
        try:
            assert len(_transact(fd, pr.ping(1))) == 1
        finally:
            os.close(fd)


def test_a_late_servo_does_not_block_the_others() -> None:
    # Servo 1 answers 300 ms late; servo 2, asked right after, answers at once: the thread is not asleep.
    with ServoBusEmulator(faults=["late:1:300"]) as emu:
        fd = open_raw(emu.path)
        try:
            os.write(fd, pr.ping(1))
            t0 = time.monotonic()
            (p,) = _transact(fd, pr.ping(2))
            dt2 = time.monotonic() - t0
            assert p.id == 2
            (p1,) = _transact(fd, b"")
            dt1 = time.monotonic() - t0
        finally:
            os.close(fd)
    assert p1.id == 1 and dt1 >= 0.29
    assert dt2 < dt1 / 2  # a baseline in the same test: the late servo's own delay
    assert emu.collisions == 1  # the master talked while servo 1's reply was due


def test_hardware_error_drops_torque_sets_alert_until_reboot() -> None:
    with ServoBusEmulator() as emu:
        fd = open_raw(emu.path)
        try:
            _transact(fd, pr.write(pr.BROADCAST, ct.TORQUE_ENABLE[0], b"\x01"), 0, 0.05)
            _transact(fd, pr.ping(1))  # answered after the broadcast was applied
            assert all(emu.torques().values())
            emu.inject("hwerror:3:overload")
            assert not emu.torques()[3] and emu.torques()[2]
            (p,) = _transact(fd, pr.read(3, *ct.HARDWARE_ERROR_STATUS))
            assert p.error == pr.ALERT and p.data == bytes([1 << 5])
            assert pr.describe_hardware_error(p.data[0]) == "overload"
            (p,) = _transact(fd, pr.write(3, ct.TORQUE_ENABLE[0], b"\x01"))
            assert p.error & 0x7F == 1 and not emu.torques()[3]  # Result Fail: no torque before a reboot
            (p,) = _transact(fd, pr.reboot(3))
            (p,) = _transact(fd, pr.read(3, *ct.HARDWARE_ERROR_STATUS))
            assert p.error == 0 and p.data == b"\x00"
        finally:
            os.close(fd)


def test_named_faults_drop_crc_short_silent_noise() -> None:
    with ServoBusEmulator(faults=["silent:2", "short:1", "noise:2000"], seed=1) as emu:
        fd = open_raw(emu.path)
        try:
            assert _transact(fd, pr.ping(2), timeout=0.1) == []
            (p,) = _transact(fd, pr.read(1, *ct.PRESENT_POSITION))
            assert len(p.data) == 2  # half of the 4 bytes asked for, in a well-formed packet
            time.sleep(0.05)
            assert emu.noise_bytes >= 20
            emu.clear_faults()
            emu.inject("drop:1")
            assert _transact(fd, pr.ping(1), timeout=0.1) == [] and emu.dropped == 1
            emu.clear_faults()
            emu.inject("crc:1")
            assert _transact(fd, pr.ping(1), timeout=0.1) == []
        finally:
            os.close(fd)


def test_fault_specs_parse_and_refuse_clearly() -> None:
    assert str(parse_fault("late:3:20")) == "late:3:20"
    assert parse_fault("silent:all").id == -1
    assert parse_fault("hwerror:4:2@1.5").after == 1.5
    for bad, msg in [
        ("drop:2", "not in 0..1"),
        ("late:3", "takes 2"),
        ("wobble:1", "unknown fault"),
        ("hwerror:1:9", "hardware error bit"),
        ("silent:x", "not an integer"),
    ]:
        with pytest.raises(FaultSpecError, match=msg):
            parse_fault(bad)


class _Recorder:
    """A model that records commands and reports a fixed sample (the seam another module implements)."""

    def __init__(self) -> None:
        self.commands: list[ServoCommand] = []

    def command(self, t: float, cmd: ServoCommand) -> None:
        self.commands.append(cmd)

    def sample(self, t: float) -> ServoSample:
        return ServoSample(position=0.25, velocity=-0.5, current=1.0)


def test_the_servo_model_seam() -> None:
    models: dict[int, _Recorder] = {}

    def factory(i: int, info: ct.ModelInfo, q0: float) -> _Recorder:
        models[i] = _Recorder()
        return models[i]

    m = ct.model_info(54024)
    with ServoBusEmulator([1], model_factory=factory) as emu:
        fd = open_raw(emu.path)
        try:
            _transact(fd, pr.write(1, ct.TORQUE_ENABLE[0], b"\x01"))
            _transact(fd, pr.write(1, ct.GOAL_POSITION[0], struct.pack("<i", int(m.rad_to_pulse(0.5)))))
            (p,) = _transact(fd, pr.read(1, ct.PRESENT_POSITION[0], 12))
        finally:
            os.close(fd)
    q, v = struct.unpack_from("<ii", p.data)
    cur = struct.unpack_from("<h", p.data, 10)[0]
    assert m.pulse_to_rad(q) == pytest.approx(0.25, abs=1e-4)
    assert m.raw_to_rad_s(v) == pytest.approx(-0.5, abs=1e-3)
    assert cur == round(1000.0 / m.current_unit_ma)
    on, goal = models[1].commands[-2:]
    assert on.torque and on.goal == pytest.approx(0.25, abs=1e-4)  # torque on: goal := present
    assert goal.goal == pytest.approx(0.5, abs=1e-4) and goal.velocity_cap == pytest.approx(
        float(m.raw_to_rad_s(m.velocity_limit))
    )
