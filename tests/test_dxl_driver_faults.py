"""Driver bugs of issue #10, each against the emulator over a real pty: stale replies, short replies,
transmissions that skip the bus, a torque-off stuck behind a queue, unconfirmed torque-off, hardware errors."""

from __future__ import annotations

import asyncio
import inspect
import logging

import numpy as np
import pytest

from hilrt.runtime import WallClock
from hilrt.types import JointCommand
from hilrt_dynamixel import control_table as ct
from hilrt_dynamixel.arm import DynamixelArm, ServoHardwareError
from hilrt_dynamixel.driver import BusError, DynamixelBus, PreemptedError
from hilrt_dynamixel.emulator import ServoBusEmulator

IDS = [1, 2, 3, 4, 5, 6]


async def _maybe(x: object) -> None:
    if inspect.isawaitable(x):
        await x


def test_a_late_reply_of_another_request_is_not_taken_for_a_read() -> None:
    # The model-number read times out; its reply (2 bytes: 54024) arrives while the position read waits.
    async def main(emu: ServoBusEmulator) -> None:
        bus = DynamixelBus(emu.path, timeout=0.03, retries=0)
        await bus.open()
        with pytest.raises(BusError):
            await bus.read(1, ct.MODEL_NUMBER, timeout=0.03)
        bus.timeout = 0.5
        pos = await bus.read(1, ct.PRESENT_POSITION, signed=True, timeout=0.5)
        assert pos == 0  # not -11512 (54024 read as a signed 16-bit position)
        assert bus.stats.discarded >= 1
        await bus.close()

    with ServoBusEmulator(faults=["late:1:80"]) as emu:
        asyncio.run(main(emu))


def test_a_short_reply_is_a_fault_not_a_struct_error() -> None:
    async def main(emu: ServoBusEmulator) -> None:
        clock = WallClock()
        arm = DynamixelArm("left", DynamixelBus(emu.path, timeout=0.03, retries=1), IDS, clock)
        await arm.connect()
        first = arm.last
        emu.inject("short:1")
        state = await arm.read()
        assert state is first  # the previous reading: stale
        (f,) = arm.faults()
        assert f.kind == "bus_timeout" and "a reply of 4 data bytes, expected 8" in f.message
        await arm.bus.close()
        clock.close()

    with ServoBusEmulator() as emu:
        asyncio.run(main(emu))


def test_sync_write_waits_for_the_replies_on_the_bus() -> None:
    async def main(emu: ServoBusEmulator) -> None:
        bus = DynamixelBus(emu.path, timeout=0.3, retries=0)
        await bus.open()
        read = asyncio.ensure_future(bus.sync_read(ct.PRESENT_POSITION[0], 8, IDS))
        await asyncio.sleep(0.01)  # the read is on the wire, servo 1's reply is due in 60 ms
        await _maybe(bus.sync_write(ct.GOAL_POSITION, dict.fromkeys(IDS, 0)))
        await _maybe(bus.broadcast_write(ct.LED_RED if hasattr(ct, "LED_RED") else (563, 1), 1))
        assert sorted(await read) == IDS
        await asyncio.sleep(0.02)
        assert emu.collisions == 0  # nothing was sent while a reply was due
        await bus.close()

    with ServoBusEmulator(faults=["late:1:60"]) as emu:
        asyncio.run(main(emu))


def test_torque_off_jumps_the_queue_and_is_confirmed() -> None:
    # Replies are slow (25 ms) but inside the timeout; 12 reads are queued when the fault happens.
    async def main(emu: ServoBusEmulator) -> None:
        clock = WallClock()
        arm = DynamixelArm("left", DynamixelBus(emu.path, timeout=0.2, retries=0), IDS, clock)
        await arm.connect()
        await arm.enable()
        emu.reply_delay = 0.025
        queue = [asyncio.ensure_future(arm.bus.sync_read(ct.PRESENT_POSITION[0], 8, IDS)) for _ in range(12)]
        await asyncio.sleep(0.005)
        served_before = emu.packets
        await arm.disable()
        got = await asyncio.gather(*queue, return_exceptions=True)
        dropped = [g for g in got if isinstance(g, PreemptedError)]
        assert len(dropped) == 12  # the one in flight abandoned, the 11 waiting dropped
        res = arm.last_torque_off
        assert res is not None and res.ok and res.confirmed == tuple(IDS)
        # The torque-off came right after the request in flight, not behind the queue.
        assert emu.packets - served_before <= 2 + res.sent  # torque-off(s) + their read-backs
        assert not any(emu.torques().values())
        assert arm.bus.stats.torque_off_latency and arm.faults() == []
        await arm.bus.close()
        clock.close()

    with ServoBusEmulator() as emu:
        asyncio.run(main(emu))


def test_an_unconfirmed_torque_off_is_reported_loudly(caplog: pytest.LogCaptureFixture) -> None:
    async def main(emu: ServoBusEmulator) -> None:
        clock = WallClock()
        arm = DynamixelArm("right", DynamixelBus(emu.path, timeout=0.02, retries=0), IDS, clock)
        await arm.connect()
        await arm.enable()
        emu.inject("silent:4")
        await arm.disable()
        (f,) = arm.faults()
        assert f.kind == "torque_off_unconfirmed" and f"{arm.joint_names[3]} (servo 4)" in f.message
        assert not any(emu.torques().values())  # it did go out; only servo 4 could not say so
        await arm.bus.close()
        clock.close()

    with caplog.at_level(logging.ERROR, "hilrt.dynamixel"), ServoBusEmulator() as emu:
        asyncio.run(main(emu))
    assert "TORQUE OFF NOT CONFIRMED" in caplog.text and "[4]" in caplog.text


def test_hardware_error_names_arm_joint_servo_and_bits_and_is_not_retried() -> None:
    async def main(emu: ServoBusEmulator) -> None:
        clock = WallClock()
        arm = DynamixelArm("left", DynamixelBus(emu.path, timeout=0.05), IDS, clock)
        await arm.connect()
        await arm.enable()
        await arm.write(JointCommand(np.full(6, 0.05)))
        emu.inject("hwerror:3:overload")
        emu.inject("hwerror:3:overheating")
        await arm.read()
        (f,) = arm.faults()
        assert f.kind == "hardware_error"
        name = arm.joint_names[2]
        assert f"left arm, joint {name} (servo 3): hardware error overheating, overload" in f.message
        assert "hilrt dxl reboot" in f.message and "--ids 3" in f.message
        await arm.read()
        assert arm.faults() == []  # reported once, not every tick
        with pytest.raises(ServoHardwareError, match="servo 3"):
            await arm.enable()
        with pytest.raises(ServoHardwareError, match="servo 3"):  # a reconnect reads 892 first
            await arm.connect()
        await arm.bus.close()
        clock.close()

    with ServoBusEmulator() as emu:
        asyncio.run(main(emu))
