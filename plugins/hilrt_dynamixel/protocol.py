"""Dynamixel Protocol 2.0 packets as pure functions (shared/specs/dynamixel-pro.md, "Packets").

Instruction: ``FF FF FD 00 | ID | LEN_L LEN_H | INST | PARAMS… | CRC_L CRC_H`` with LEN = params + 3 (after
stuffing). A status packet is the same with INST = 0x55 and the error byte as the first parameter. The CRC
(CRC-16/BUYPASS: polynomial 0x8005, init 0, no reflection) covers every byte from the first FF to the last
parameter, after stuffing.

>>> ping(1).hex(" ")
'ff ff fd 00 01 03 00 01 19 4e'
>>> p = PacketParser().feed(status(1, 0, bytes([0x06, 0x04, 0x26])))[0]
>>> (p.id, p.error, p.data.hex())
(1, 0, '060426')
"""

from __future__ import annotations

import struct
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

HEADER = b"\xff\xff\xfd\x00"
BROADCAST = 0xFE
MAX_ID = 252

PING = 0x01
READ = 0x02
WRITE = 0x03
REBOOT = 0x08
STATUS = 0x55
SYNC_READ = 0x82
SYNC_WRITE = 0x83
BULK_READ = 0x92
BULK_WRITE = 0x93

MAX_LENGTH = 1024
"""Longest LEN the parser accepts; a longer one is taken as noise and the parser resynchronises."""


def _crc_table() -> list[int]:
    table = []
    for i in range(256):
        c = i << 8
        for _ in range(8):
            c = ((c << 1) ^ 0x8005) if c & 0x8000 else (c << 1)
        table.append(c & 0xFFFF)
    return table


_TABLE = _crc_table()


def crc16(data: bytes | bytearray | memoryview) -> int:
    """CRC-16 of ``data`` as the Dynamixel protocol computes it.

    >>> hex(crc16(bytes.fromhex("FFFFFD00010300 01")))
    '0x4e19'
    """
    crc = 0
    table = _TABLE
    for b in data:
        crc = ((crc << 8) ^ table[((crc >> 8) ^ b) & 0xFF]) & 0xFFFF
    return crc


def stuff(body: bytes) -> bytes:
    """``body`` (INST..last param) with an ``FD`` inserted after every ``FF FF FD``."""
    return body.replace(b"\xff\xff\xfd", b"\xff\xff\xfd\xfd")


def unstuff(body: bytes) -> bytes:
    """Inverse of :func:`stuff`."""
    return body.replace(b"\xff\xff\xfd\xfd", b"\xff\xff\xfd")


def packet(dxl_id: int, instruction: int, params: bytes = b"") -> bytes:
    """A complete packet (stuffed, with CRC) for ``dxl_id``."""
    if not 0 <= dxl_id <= 0xFE:
        raise ValueError(f"Dynamixel id {dxl_id} out of range 0..254")
    body = stuff(bytes([instruction]) + bytes(params))
    head = HEADER + struct.pack("<BH", dxl_id, len(body) + 2)
    crc = crc16(head + body)
    return head + body + struct.pack("<H", crc)


def ping(dxl_id: int) -> bytes:
    return packet(dxl_id, PING)


def read(dxl_id: int, address: int, length: int) -> bytes:
    return packet(dxl_id, READ, struct.pack("<HH", address, length))


def write(dxl_id: int, address: int, data: bytes) -> bytes:
    return packet(dxl_id, WRITE, struct.pack("<H", address) + bytes(data))


def reboot(dxl_id: int) -> bytes:
    return packet(dxl_id, REBOOT)


def sync_read(address: int, length: int, ids: Iterable[int]) -> bytes:
    """SYNC_READ (broadcast): each listed servo replies with ``length`` bytes from ``address``, in list order."""
    return packet(BROADCAST, SYNC_READ, struct.pack("<HH", address, length) + bytes(ids))


def sync_write(address: int, length: int, data: Mapping[int, bytes]) -> bytes:
    """SYNC_WRITE (broadcast, no reply): ``data[id]`` (``length`` bytes each) written at ``address``."""
    params = bytearray(struct.pack("<HH", address, length))
    for dxl_id, d in data.items():
        if len(d) != length:
            raise ValueError(f"sync_write: id {dxl_id} has {len(d)} bytes, expected {length}")
        params.append(dxl_id)
        params += d
    return packet(BROADCAST, SYNC_WRITE, bytes(params))


def bulk_read(items: Iterable[tuple[int, int, int]]) -> bytes:
    """BULK_READ (broadcast): ``items`` are ``(id, address, length)``; one status per id, in list order."""
    params = b"".join(struct.pack("<BHH", i, a, n) for i, a, n in items)
    return packet(BROADCAST, BULK_READ, params)


def bulk_write(items: Iterable[tuple[int, int, bytes]]) -> bytes:
    """BULK_WRITE (broadcast, no reply): ``items`` are ``(id, address, data)``."""
    params = b"".join(struct.pack("<BHH", i, a, len(d)) + bytes(d) for i, a, d in items)
    return packet(BROADCAST, BULK_WRITE, params)


def properly_stuffed(body: bytes) -> bool:
    """Whether every ``FF FF FD`` in a received (still stuffed) INST..params ``body`` is followed by ``FD``.

    >>> properly_stuffed(stuff(b"\\x03\\xff\\xff\\xfd\\x00")), properly_stuffed(b"\\x03\\xff\\xff\\xfd\\x00")
    (True, False)
    """
    i = body.find(b"\xff\xff\xfd")
    while i >= 0:
        if i + 3 >= len(body) or body[i + 3] != 0xFD:
            return False
        i = body.find(b"\xff\xff\xfd", i + 4)
    return True


def status(dxl_id: int, error: int, data: bytes = b"") -> bytes:
    """A status packet (what a servo replies)."""
    return packet(dxl_id, STATUS, bytes([error & 0xFF]) + bytes(data))


def int32s(values: Iterable[int]) -> list[bytes]:
    """Little-endian two's-complement 4-byte encodings."""
    return [struct.pack("<i", int(v)) for v in values]


# -- parsing ------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Packet:
    """One received packet (unstuffed). For a status packet ``instruction`` is 0x55 and ``params[0]`` the error."""

    id: int
    instruction: int
    params: bytes

    @property
    def is_status(self) -> bool:
        return self.instruction == STATUS

    @property
    def error(self) -> int:
        """The status packet's error byte."""
        return self.params[0] if self.params else 0

    @property
    def data(self) -> bytes:
        """The status packet's data (after the error byte)."""
        return self.params[1:]


@dataclass(frozen=True)
class CorruptPacket:
    """A complete packet the parser dropped: ``reason`` ``"crc"`` (the CRC did not match) or ``"stuffing"``
    (an ``FF FF FD`` inside the body without the stuffing ``FD``: a real servo's receiver takes that for a new
    header and loses the packet)."""

    id: int
    raw: bytes
    reason: str = "crc"


class PacketParser:
    """Streaming parser: feed it bytes as they arrive, get whole packets (and CRC failures) back.

    Garbage before a header is skipped; a partial packet waits for the rest; a packet whose LEN is absurd is
    treated as noise (the search restarts one byte later). ``skipped`` counts the bytes thrown away.
    """

    def __init__(self) -> None:
        self._buf = bytearray()
        self.skipped = 0

    def reset(self) -> None:
        """Forget any partial packet (a servo does this after a 1.5 ms gap between bytes)."""
        self.skipped += len(self._buf)
        self._buf.clear()

    @property
    def pending(self) -> int:
        """Bytes held waiting for the rest of a packet."""
        return len(self._buf)

    def feed(self, data: bytes) -> list[Packet | CorruptPacket]:
        buf = self._buf
        buf += data
        out: list[Packet | CorruptPacket] = []
        while True:
            i = buf.find(HEADER)
            if i < 0:
                # Keep a possible header prefix at the end (FF, FF FF, FF FF FD).
                keep = 0
                for k in (3, 2, 1):
                    if len(buf) >= k and bytes(buf[-k:]) == HEADER[:k]:
                        keep = k
                        break
                self.skipped += len(buf) - keep
                del buf[: len(buf) - keep]
                return out
            if i:
                self.skipped += i
                del buf[:i]
            if len(buf) < 7:
                return out
            length = buf[5] | (buf[6] << 8)
            if length < 3 or length > MAX_LENGTH:
                self.skipped += 1
                del buf[:1]
                continue
            total = 7 + length
            if len(buf) < total:
                return out
            raw = bytes(buf[:total])
            del buf[:total]
            crc = raw[-2] | (raw[-1] << 8)
            if crc16(raw[:-2]) != crc:
                out.append(CorruptPacket(raw[4], raw))
                continue
            if not properly_stuffed(raw[7:-2]):
                out.append(CorruptPacket(raw[4], raw, "stuffing"))
                continue
            body = unstuff(raw[7:-2])
            out.append(Packet(raw[4], body[0], body[1:]))


# -- errors -------------------------------------------------------------------------------------------------
ALERT = 0x80
ERRORS: dict[int, str] = {
    1: "Result Fail",
    2: "Instruction Error",
    3: "CRC Error",
    4: "Data Range Error",
    5: "Data Length Error",
    6: "Data Limit Error",
    7: "Access Error",
}
HARDWARE_ERRORS: dict[int, str] = {
    0: "input voltage",
    1: "hall sensor",
    2: "overheating",
    3: "encoder",
    4: "electrical shock",
    5: "overload",
}


def describe_error(error: int) -> str:
    """The status error byte as words; ``""`` for 0.

    >>> describe_error(0x86)
    'Data Limit Error; Alert (read Hardware Error Status)'
    """
    parts = []
    code = error & 0x7F
    if code:
        parts.append(ERRORS.get(code, f"unknown error {code}"))
    if error & ALERT:
        parts.append("Alert (read Hardware Error Status)")
    return "; ".join(parts)


def describe_hardware_error(bits: int) -> str:
    """Hardware Error Status (address 892) bits as words."""
    return ", ".join(name for bit, name in HARDWARE_ERRORS.items() if bits & (1 << bit))


__all__ = [
    "BROADCAST",
    "CorruptPacket",
    "Packet",
    "PacketParser",
    "bulk_read",
    "bulk_write",
    "crc16",
    "describe_error",
    "describe_hardware_error",
    "packet",
    "ping",
    "properly_stuffed",
    "read",
    "reboot",
    "status",
    "stuff",
    "sync_read",
    "sync_write",
    "unstuff",
    "write",
]
