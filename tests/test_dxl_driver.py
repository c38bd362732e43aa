"""The asyncio driver and DynamixelArm against the emulator over a pty: transactions, retries, faults."""

from __future__ import annotations

import asyncio

import numpy as np
import pytest

from hilrt.runtime import WallClock
from hilrt.types import JointCommand
from hilrt_dynamixel import control_table as ct
from hilrt_dynamixel.arm import DynamixelArm
from hilrt_dynamixel.driver import BusError, DynamixelBus, StatusError
from hilrt_dynamixel.emulator import ServoBusEmulator

IDS = [1, 2, 3, 4, 5, 6]
# Per-attempt timeout where a reply must come: generous, so a host stalled under load never turns a slow reply
# into a timeout (a counted timeout, a retry, a stale reading). The timeouts under test are set where they are.
T = 2.0


def test_exchange_reads_every_servo_and_applies_goals() -> None:
    async def main(emu: ServoBusEmulator) -> None:
        bus = DynamixelBus(emu.path, timeout=T)
        await bus.open()
        assert await bus.ping(1, timeout=T) == (54024, 0x26)
        assert await bus.ping(42, timeout=0.02) is None
        assert bus.stats.timeouts == 2  # the two attempts to ping 42 (nobody answers)
        for i in IDS:
            await bus.write(i, ct.TORQUE_ENABLE, 1, timeout=T)
        with pytest.raises(StatusError, match="Access Error"):
            await bus.write(1, ct.RETURN_DELAY_TIME, 0, timeout=T)
        with pytest.raises(StatusError, match="Data Limit Error"):
            await bus.write(1, ct.GOAL_POSITION, 10**6, timeout=T)
        goals = {i: 1000 * i for i in IDS}
        replies = await bus.exchange(ct.GOAL_POSITION, goals, ct.PRESENT_POSITION[0], 8, IDS)
        assert sorted(replies) == IDS
        replies = await bus.sync_read(ct.GOAL_POSITION[0], 4, IDS)
        assert {i: int.from_bytes(p.data, "little", signed=True) for i, p in replies.items()} == goals
        assert bus.stats.timeouts == 2 and bus.stats.crc_errors == 0 and bus.stats.retries == 1
        await bus.close()

    with ServoBusEmulator() as emu:
        asyncio.run(main(emu))


def test_bad_crc_is_counted_and_retried_and_silence_raises() -> None:
    async def main(emu: ServoBusEmulator) -> None:
        bus = DynamixelBus(emu.path, timeout=T, retries=1)
        await bus.open()
        emu.corrupt_replies = 1
        replies = await bus.sync_read(ct.PRESENT_POSITION[0], 8, IDS)
        assert sorted(replies) == IDS
        assert bus.stats.crc_errors == 1 and bus.stats.retries == 1 and bus.stats.timeouts == 0
        emu.silent = True
        bus.timeout = 0.05  # silence: both attempts time out
        with pytest.raises(BusError, match=r"no valid reply from servo\(s\) \[1, 2, 3, 4, 5, 6\]"):
            await bus.sync_read(ct.PRESENT_POSITION[0], 8, IDS)
        assert bus.stats.timeouts == 2 and bus.stats.failures == 1
        await bus.close()

    with ServoBusEmulator() as emu:
        asyncio.run(main(emu))


def test_arm_connect_programs_return_delay_and_reports_faults() -> None:
    async def main(emu: ServoBusEmulator) -> None:
        clock = WallClock()
        arm = DynamixelArm("left", DynamixelBus(emu.path, timeout=T), IDS, clock)
        await arm.connect()
        assert [m.name for m in arm.models][::2] == ["H54-200-S500-R", "H54-100-S500-R", "H42-20-S300-R"]
        assert all(s.get(ct.RETURN_DELAY_TIME) == 0 for s in emu.servos.values())
        await arm.enable()
        assert all(emu.torques().values())
        q = np.array([0.1, -0.1, 0.05, 0.0, 0.2, -0.2])
        await arm.write(JointCommand(q))
        await asyncio.sleep(0.4)
        s1 = await arm.read()
        assert np.allclose(s1.position, q, atol=1e-3)
        assert arm.faults() == []
        emu.silent = True
        arm.bus.timeout = 0.05  # silence: the read times out
        s2 = await arm.read()
        assert s2 is s1  # stale: the previous reading
        assert [f.kind for f in arm.faults()] == ["bus_timeout"]
        await arm.disable()  # a broadcast: works without replies
        await asyncio.sleep(0.05)
        assert not any(emu.torques().values())
        await arm.bus.close()
        clock.close()

    with ServoBusEmulator(return_delay=250) as emu:
        asyncio.run(main(emu))


def test_unknown_model_is_refused_at_connect() -> None:
    async def main(emu: ServoBusEmulator) -> None:
        emu.servos[3]._put(ct.MODEL_NUMBER, 54025)  # an (A)-firmware servo
        arm = DynamixelArm("right", DynamixelBus(emu.path, timeout=T), IDS, WallClock())
        with pytest.raises(ct.UnknownModelError, match=r"54025.*different control table"):
            await arm.connect()
        await arm.bus.close()

    with ServoBusEmulator() as emu:
        asyncio.run(main(emu))


def test_a_late_reply_is_discarded_not_taken_for_the_next() -> None:
    async def main(emu: ServoBusEmulator) -> None:
        bus = DynamixelBus(emu.path, timeout=0.03, retries=0)
        await bus.open()
        emu.reply_delay = 0.08
        sent = emu.replies
        with pytest.raises(BusError):
            await bus.sync_read(ct.PRESENT_POSITION[0], 4, [1])
        while emu.replies == sent:  # the late reply (position 0) is written after the timeout...
            await asyncio.sleep(0.01)
        while not bus._proto.packets:  # ...and read into the driver while its loop is idle
            await asyncio.sleep(0.01)
        emu.reply_delay = 0.0
        bus.timeout = T  # this reply must come (retries=0)
        with emu.lock:
            emu.servos[1].motion.q = float(emu.servos[1].model.pulse_to_rad(1234))  # torque off: it stays
        replies = await bus.sync_read(ct.PRESENT_POSITION[0], 4, [1])
        assert int.from_bytes(replies[1].data, "little", signed=True) == 1234
        assert bus.stats.discarded == 1
        await bus.close()

    with ServoBusEmulator() as emu:
        asyncio.run(main(emu))
