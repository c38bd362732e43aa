"""Protocol 2.0 packets: the e-manual's CRC vectors, stuffing, builders and the streaming parser."""

from __future__ import annotations

import struct

from hypothesis import given, settings
from hypothesis import strategies as st

from hilrt_dynamixel import protocol as pr


def _crc_bytes(hexstr: str) -> bytes:
    return struct.pack("<H", pr.crc16(bytes.fromhex(hexstr)))


def test_crc_matches_the_emanual_vectors() -> None:
    assert _crc_bytes("FFFFFD00 01 0300 01") == bytes.fromhex("194E")
    assert _crc_bytes("FFFFFD00 01 0700 55 00 060426") == bytes.fromhex("655D")
    assert _crc_bytes("FFFFFD00 01 0700 02 8400 0400") == bytes.fromhex("1D15")
    assert _crc_bytes("FFFFFD00 FE 0900 82 8400 0400 0102") == bytes.fromhex("CEFA")


def test_builders_produce_the_emanual_packets() -> None:
    assert pr.ping(1) == bytes.fromhex("FFFFFD00 01 0300 01 194E")
    assert pr.read(1, 132, 4) == bytes.fromhex("FFFFFD00 01 0700 02 8400 0400 1D15")
    assert pr.sync_read(132, 4, [1, 2]) == bytes.fromhex("FFFFFD00 FE 0900 82 8400 0400 0102 CEFA")
    assert pr.status(1, 0, bytes([6, 4, 0x26])) == bytes.fromhex("FFFFFD00 01 0700 55 00 060426 655D")


def test_sync_write_layout_and_length_check() -> None:
    pkt = pr.sync_write(596, 4, {1: pr.int32s([10])[0], 2: pr.int32s([-1])[0]})
    p = pr.PacketParser().feed(pkt)[0]
    assert isinstance(p, pr.Packet)
    assert p.id == pr.BROADCAST and p.instruction == pr.SYNC_WRITE
    assert p.params == struct.pack("<HH", 596, 4) + b"\x01" + struct.pack("<i", 10) + b"\x02" + b"\xff" * 4
    try:
        pr.sync_write(596, 4, {1: b"\x00"})
    except ValueError as exc:
        assert "expected 4" in str(exc)
    else:
        raise AssertionError("short data accepted")


def test_stuffing_counts_in_len_and_is_removed() -> None:
    data = b"\xff\xff\xfd\x01"
    pkt = pr.write(1, 596, data)
    assert b"\xff\xff\xfd\xfd\x01" in pkt
    assert pkt[5] | (pkt[6] << 8) == 1 + 2 + 5 + 2  # inst + addr + stuffed data + crc
    p = pr.PacketParser().feed(pkt)[0]
    assert isinstance(p, pr.Packet) and p.params == struct.pack("<H", 596) + data


def test_parser_skips_garbage_waits_for_partial_and_flags_bad_crc() -> None:
    parser = pr.PacketParser()
    good = pr.status(3, 0, b"\x01\x02")
    bad = bytearray(pr.status(4, 0, b"\x01\x02"))
    bad[-1] ^= 0xFF
    stream = b"\x00\x13\xff\xff" + good + bytes(bad) + good
    out = parser.feed(stream[:10])
    assert out == []
    out = parser.feed(stream[10:])
    assert [type(x).__name__ for x in out] == ["Packet", "CorruptPacket", "Packet"]
    assert out[0].id == 3 and out[0].data == b"\x01\x02"
    assert out[1].id == 4
    assert parser.pending == 0 and parser.skipped == 4


def test_parser_resyncs_after_absurd_length() -> None:
    junk = pr.HEADER + b"\x01\xff\xff"  # LEN 65535
    out = pr.PacketParser().feed(junk + pr.ping(7))
    assert len(out) == 1 and out[0].id == 7


def test_error_descriptions() -> None:
    assert pr.describe_error(0) == ""
    assert pr.describe_error(6) == "Data Limit Error"
    assert pr.describe_error(7 | 0x80) == "Access Error; Alert (read Hardware Error Status)"
    assert pr.describe_hardware_error(0b100100) == "overheating, overload"


@settings(max_examples=200, deadline=None)
@given(
    dxl_id=st.integers(0, 252),
    inst=st.sampled_from([pr.PING, pr.READ, pr.WRITE, pr.STATUS, pr.SYNC_READ]),
    params=st.binary(max_size=64),
    garbage=st.binary(max_size=16).filter(lambda b: b"\xff" not in b),
    cut=st.integers(0, 200),
)
def test_round_trip_through_stream(dxl_id: int, inst: int, params: bytes, garbage: bytes, cut: int) -> None:
    pkt = pr.packet(dxl_id, inst, params)
    stream = garbage + pkt + pkt
    cut = min(cut, len(stream))
    parser = pr.PacketParser()
    out = parser.feed(stream[:cut]) + parser.feed(stream[cut:])
    assert len(out) == 2
    for p in out:
        assert isinstance(p, pr.Packet)
        assert (p.id, p.instruction, p.params) == (dxl_id, inst, params)


@given(st.binary(max_size=64))
def test_unstuff_inverts_stuff(body: bytes) -> None:
    assert pr.unstuff(pr.stuff(body)) == body
