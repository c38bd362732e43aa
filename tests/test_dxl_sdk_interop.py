"""The official ``dynamixel_sdk`` (Protocol 2.0 low-level API) talks to the emulator over the pty."""

from __future__ import annotations

import time
from collections.abc import Iterator

import dynamixel_sdk as sdk
import pytest

from hilrt_dynamixel import control_table as ct
from hilrt_dynamixel.emulator import ServoBusEmulator

IDS = (1, 2, 3, 4, 5, 6)


@pytest.fixture
def sdk_bus(
    monkeypatch: pytest.MonkeyPatch,
) -> Iterator[tuple[ServoBusEmulator, sdk.PortHandler, sdk.Protocol2PacketHandler]]:
    # The SDK's reply timeout is bytes·10/baud + 2·LATENCY_TIMER ms (≈ 34 ms): a stall of the shared CI host
    # longer than that fails a read that is correct on the wire. This test checks the protocol, not the SDK's
    # timing, so give it the SDK's own knob (timing is compared in hilrt_dynamixel.bench).
    monkeypatch.setattr(sdk.port_handler, "LATENCY_TIMER", 250)
    with ServoBusEmulator() as emu:
        port = sdk.PortHandler(emu.path)
        assert port.openPort() and port.setBaudRate(3_000_000)
        try:
            yield emu, port, sdk.PacketHandler(2.0)
        finally:
            port.closePort()


def test_sdk_ping_read_write_sync(sdk_bus) -> None:  # type: ignore[no-untyped-def]
    emu, port, ph = sdk_bus
    model, res, err = ph.ping(port, 1)
    assert (model, res, err) == (54024, sdk.COMM_SUCCESS, 0)
    model, res, err = ph.read2ByteTxRx(port, 6, ct.MODEL_NUMBER[0])
    assert (model, res) == (51200, sdk.COMM_SUCCESS)

    for i in IDS:
        res, err = ph.write1ByteTxRx(port, i, ct.TORQUE_ENABLE[0], 1)
        assert (res, err) == (sdk.COMM_SUCCESS, 0)
    res, err = ph.write1ByteTxRx(port, 1, ct.RETURN_DELAY_TIME[0], 0)
    assert (res, err) == (sdk.COMM_SUCCESS, 7)  # Access Error: EEPROM with torque on

    goals = {
        i: int(ct.model_info(54024 if i <= 2 else 53768 if i <= 4 else 51200).rad_to_pulse(0.01 * i))
        for i in IDS
    }
    gsw = sdk.GroupSyncWrite(port, ph, ct.GOAL_POSITION[0], 4)
    for i, g in goals.items():
        assert gsw.addParam(i, list((g & 0xFFFFFFFF).to_bytes(4, "little")))
    assert gsw.txPacket() == sdk.COMM_SUCCESS
    time.sleep(0.3)  # txPacket returns before the emulator applied it; the servos need time to get there

    gsr = sdk.GroupSyncRead(port, ph, ct.PRESENT_POSITION[0], 8)
    for i in IDS:
        assert gsr.addParam(i)
    assert gsr.txRxPacket() == sdk.COMM_SUCCESS
    for i in IDS:
        raw = gsr.getData(i, ct.PRESENT_POSITION[0], 4)
        signed = raw - (1 << 32) if raw >= 1 << 31 else raw  # the SDK returns unsigned values
        assert abs(signed - goals[i]) <= 2
    assert emu.crc_errors == 0


def test_sdk_bulk_read_and_bulk_write(sdk_bus) -> None:  # type: ignore[no-untyped-def]
    # ROBOTIS' own controller for these arms reads with GroupBulkRead: different items from different servos.
    emu, port, ph = sdk_bus
    gbw = sdk.GroupBulkWrite(port, ph)
    assert gbw.addParam(2, ct.RETURN_DELAY_TIME[0], 1, [9])
    assert gbw.addParam(5, ct.RETURN_DELAY_TIME[0], 1, [4])
    assert gbw.txPacket() == sdk.COMM_SUCCESS
    gbr = sdk.GroupBulkRead(port, ph)
    assert gbr.addParam(1, ct.MODEL_NUMBER[0], 2)
    assert gbr.addParam(2, ct.RETURN_DELAY_TIME[0], 1)
    assert gbr.addParam(5, ct.RETURN_DELAY_TIME[0], 1)
    assert gbr.addParam(6, ct.PRESENT_POSITION[0], 8)
    assert gbr.txRxPacket() == sdk.COMM_SUCCESS  # after the write: the emulator handles packets in order
    assert gbr.getData(1, ct.MODEL_NUMBER[0], 2) == 54024
    assert gbr.getData(2, ct.RETURN_DELAY_TIME[0], 1) == 9
    assert gbr.getData(5, ct.RETURN_DELAY_TIME[0], 1) == 4
    assert gbr.isAvailable(6, ct.PRESENT_POSITION[0], 4)
    assert emu.crc_errors == 0 and emu.unstuffed == 0


def test_transaction_bench_runs_all_three_clients(capsys) -> None:  # type: ignore[no-untyped-def]
    from hilrt_dynamixel.bench import measure

    res = measure(ticks=20, rounds=1)
    assert {"raw", "driver", "sdk"} <= set(res)
    assert all(res[k]["p50_ms"] > 0 for k in ("raw", "driver", "sdk"))
