"""The servo-bus emulator over a real pty: replies, errors, silence on bad CRC, motion on wall time."""

from __future__ import annotations

import os
import select
import struct
import time
from collections.abc import Iterator

import pytest

from hilrt_dynamixel import control_table as ct
from hilrt_dynamixel import protocol as pr
from hilrt_dynamixel.emulator import ServoBusEmulator, open_raw


@pytest.fixture
def bus() -> Iterator[tuple[ServoBusEmulator, int]]:
    with ServoBusEmulator() as emu:
        fd = open_raw(emu.path, 3_000_000)
        try:
            yield emu, fd
        finally:
            os.close(fd)


def _transact(fd: int, pkt: bytes, n_replies: int = 1, timeout: float = 5.0) -> list[pr.Packet]:
    os.write(fd, pkt)
    parser = pr.PacketParser()
    out: list[pr.Packet] = []
    end = time.monotonic() + timeout
    while len(out) < n_replies:
        left = end - time.monotonic()
        if left <= 0 or not select.select([fd], [], [], left)[0]:
            break
        for p in parser.feed(os.read(fd, 4096)):
            assert isinstance(p, pr.Packet)
            out.append(p)
    return out


def test_ping_and_read_model(bus: tuple[ServoBusEmulator, int]) -> None:
    _, fd = bus
    (p,) = _transact(fd, pr.ping(3))
    assert p.id == 3 and p.error == 0 and struct.unpack("<HB", p.data)[0] == 53768
    (p,) = _transact(fd, pr.read(5, *ct.MODEL_NUMBER))
    assert struct.unpack("<H", p.data)[0] == 51200
    assert _transact(fd, pr.ping(9), timeout=0.05) == []  # nobody with id 9
    assert [p.id for p in _transact(fd, pr.ping(pr.BROADCAST), 6)] == [1, 2, 3, 4, 5, 6]


def test_errors(bus: tuple[ServoBusEmulator, int]) -> None:
    _, fd = bus
    (p,) = _transact(fd, pr.write(1, ct.TORQUE_ENABLE[0], b"\x01"))
    assert p.error == 0
    (p,) = _transact(fd, pr.write(1, ct.RETURN_DELAY_TIME[0], b"\x00"))
    assert pr.describe_error(p.error) == "Access Error"
    (p,) = _transact(fd, pr.write(1, ct.GOAL_POSITION[0], struct.pack("<i", 300000)))
    assert pr.describe_error(p.error) == "Data Limit Error"
    (p,) = _transact(fd, pr.read(1, 890, 10))
    assert pr.describe_error(p.error) == "Data Range Error"
    (p,) = _transact(fd, pr.packet(1, 0x04, b"\x00\x00"))
    assert pr.describe_error(p.error) == "Instruction Error"


def test_bad_crc_gets_no_reply(bus: tuple[ServoBusEmulator, int]) -> None:
    emu, fd = bus
    bad = bytearray(pr.ping(1))
    bad[-1] ^= 0x55
    assert _transact(fd, bytes(bad), timeout=0.1) == []
    assert emu.crc_errors == 1
    assert len(_transact(fd, pr.ping(1))) == 1


def test_goal_is_followed_at_the_velocity_limit(bus: tuple[ServoBusEmulator, int]) -> None:
    emu, fd = bus
    m = ct.model_info(54024)
    _transact(fd, pr.write(pr.BROADCAST, ct.TORQUE_ENABLE[0], b"\x01"), 0, timeout=0.02)
    # Cap joint 1 at 1 rad/s through Goal Velocity, then ask for 0.3 rad.
    _transact(fd, pr.write(1, ct.GOAL_VELOCITY[0], struct.pack("<i", int(m.rad_s_to_raw(1.0)))))
    goals = {i: struct.pack("<i", int(m.rad_to_pulse(0.3))) for i in (1, 2)}
    t0 = time.monotonic()
    _transact(fd, pr.sync_write(ct.GOAL_POSITION[0], 4, goals), 0, timeout=0.0)
    q1 = 0.0
    while q1 <= 0.05:  # until it has visibly moved (an emulator stalled by the host starts late)
        assert time.monotonic() < t0 + 10, "joint 1 never moved"
        time.sleep(0.02)
        replies = _transact(fd, pr.sync_read(ct.PRESENT_POSITION[0], 8, [1, 2]), 2)
        dt = time.monotonic() - t0
        q1 = m.pulse_to_rad(struct.unpack("<i", replies[0].data[:4])[0])
        v1 = m.raw_to_rad_s(struct.unpack("<i", replies[0].data[4:])[0])
        assert [p.id for p in replies] == [1, 2]
        assert q1 <= 1.0 * dt + 1e-3  # never faster than 1 rad/s
    assert v1 == pytest.approx(1.0, abs=0.01)  # on its way (0.05-0.1 rad of 0.3) at the cap
    while emu.positions()[1] != pytest.approx(0.3, abs=1e-3):  # it arrives (0.3 s at 1 rad/s)
        assert time.monotonic() < t0 + 10, emu.positions()
        time.sleep(0.02)
    assert emu.positions()[3] == pytest.approx(0.0)  # torque on but goal unchanged


def test_reboot_drops_torque_and_silent_bus_processes_writes(bus: tuple[ServoBusEmulator, int]) -> None:
    emu, fd = bus
    _transact(fd, pr.write(2, ct.TORQUE_ENABLE[0], b"\x01"))
    (p,) = _transact(fd, pr.reboot(2))
    assert p.error == 0 and not emu.torques()[2]
    emu.silent = True
    assert _transact(fd, pr.write(4, ct.TORQUE_ENABLE[0], b"\x01"), timeout=0.05) == []
    assert emu.torques()[4]
