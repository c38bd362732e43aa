"""The two file formats of a bus recording: MCAP (the default) and JSON lines.

Both hold the same records (see :mod:`hilrt.bus.record`): a sample ``{"key", "t", "encoding", "payload" |
"payload_b64"}``, a queryable's answer (the same plus ``"reply": true``) or a liveliness change ``{"key", "t",
"alive"}``. :func:`open_writer` picks the writer by format; :func:`read_records` tells the formats apart by
their first bytes, so replay and export read either.

MCAP (https://mcap.dev, what Foxglove and other robotics tools open): one channel per key (topic = the Zenoh
key), ``message_encoding`` ``json``, and the channel's schema is the JSON schema of the message kind
(``hilrt.<kind>.v1``, encoding ``jsonschema``); the Zenoh encoding is kept in the channel's metadata
(``zenoh_encoding``), replies are channels with ``hilrt_reply: "true"``, liveliness changes channels of schema
``hilrt.alive`` holding ``{"alive": bool}``. Log and publish times are the receive time in ns since the epoch.
A payload that is not JSON goes to a channel without schema, message encoding ``zenoh:<encoding>``.
"""

from __future__ import annotations

import base64
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any, Literal, Protocol

import orjson

from hilrt.bus import codec

FORMAT_VERSION = 1
MCAP_MAGIC = b"\x89MCAP0\r\n"
MCAP_PROFILE = "hilrt"
Format = Literal["mcap", "jsonl"]
FORMATS: tuple[Format, ...] = ("mcap", "jsonl")


class RecordError(ValueError):
    """A file that is not a readable bus recording."""


class RecordWriter(Protocol):
    def write(self, rec: dict[str, Any]) -> None: ...
    def flush(self) -> None: ...
    def close(self) -> None: ...


def format_of(path: Path) -> Format:
    """The format a file name asks for: ``.jsonl``/``.json`` → JSON lines, anything else MCAP."""
    return "jsonl" if Path(path).suffix.lower() in (".jsonl", ".json", ".ndjson") else "mcap"


class JsonlWriter:
    """A header line ``{"hilrt_bus_record": 1, "started", "endpoints"}``, then one record per line."""

    def __init__(self, f: IO[bytes], header: dict[str, Any]) -> None:
        self._f = f
        self.write({"hilrt_bus_record": FORMAT_VERSION, **header})

    def write(self, rec: dict[str, Any]) -> None:
        self._f.write(orjson.dumps(rec) + b"\n")

    def flush(self) -> None:
        self._f.flush()

    def close(self) -> None:
        self._f.flush()


class McapWriter:
    """Records as MCAP messages, a channel per (key, kind, encoding, reply) with its kind's JSON schema."""

    def __init__(self, f: IO[bytes], header: dict[str, Any]) -> None:
        from mcap.writer import Writer

        self._f = f
        self._w = Writer(f)
        self._w.start(profile=MCAP_PROFILE, library="hilrt")
        self._w.add_metadata(
            "hilrt_bus_record",
            {"version": str(FORMAT_VERSION), **{k: orjson.dumps(v).decode() for k, v in header.items()}},
        )
        self._schemas: dict[str, int] = {}
        self._channels: dict[tuple[str, str, str, bool], int] = {}
        self._seq = 0

    def _schema(self, name: str, schema: dict[str, Any]) -> int:
        if name not in self._schemas:
            self._schemas[name] = self._w.register_schema(name, "jsonschema", orjson.dumps(schema))
        return self._schemas[name]

    def _channel(self, key: str, kind: str, encoding: str, reply: bool) -> int:
        ident = (key, kind, encoding, reply)
        if ident not in self._channels:
            meta = {"zenoh_encoding": encoding, "hilrt_reply": "true" if reply else "false"}
            if kind == "alive":
                sid, enc = self._schema("hilrt.alive", ALIVE_SCHEMA), "json"
            elif kind:
                sid, enc = (
                    self._schema(f"hilrt.{kind}.v{codec.SCHEMA_VERSION}", codec.json_schema(kind)),
                    "json",
                )
            else:
                sid, enc = 0, f"zenoh:{encoding}"
            self._channels[ident] = self._w.register_channel(key, enc, sid, meta)
        return self._channels[ident]

    def write(self, rec: dict[str, Any]) -> None:
        t = int(rec["t"] * 1e9)
        if "alive" in rec:
            cid, data = self._channel(rec["key"], "alive", "", False), orjson.dumps({"alive": rec["alive"]})
        elif "payload" in rec:
            payload = rec["payload"]
            kind = payload.get("kind") if isinstance(payload, dict) else None
            known = isinstance(kind, str) and kind in codec.REQUIRED
            cid = self._channel(
                rec["key"], kind if known else "json", rec.get("encoding", ""), bool(rec.get("reply"))
            )
            data = orjson.dumps(payload)
        else:
            cid = self._channel(rec["key"], "", rec.get("encoding", ""), bool(rec.get("reply")))
            data = base64.b64decode(rec["payload_b64"])
        self._seq += 1
        self._w.add_message(cid, log_time=t, data=data, publish_time=t, sequence=self._seq)

    def flush(self) -> None:
        self._f.flush()

    def close(self) -> None:
        self._w.finish()
        self._f.flush()


ALIVE_SCHEMA: dict[str, Any] = {
    "title": "hilrt.alive",
    "description": "A liveliness token appeared (alive true) or went away (false).",
    "type": "object",
    "properties": {"alive": {"type": "boolean"}},
    "required": ["alive"],
}


def open_writer(f: IO[bytes], fmt: Format, header: dict[str, Any]) -> RecordWriter:
    if fmt not in FORMATS:
        raise ValueError(f"unknown recording format {fmt!r} (mcap or jsonl)")
    return McapWriter(f, header) if fmt == "mcap" else JsonlWriter(f, header)


def read_records(path: Path) -> Iterator[dict[str, Any]]:
    """The records of a recording in either format, after its header (RecordError on anything malformed)."""
    path = Path(path)
    if not path.is_file():
        raise RecordError(f"{path}: no such file")
    with open(path, "rb") as f:
        magic = f.read(len(MCAP_MAGIC))
        f.seek(0)
        if magic == MCAP_MAGIC:
            yield from _read_mcap(path, f)
        else:
            yield from _read_jsonl(path, f)


def _read_jsonl(path: Path, f: IO[bytes]) -> Iterator[dict[str, Any]]:
    first = f.readline()
    try:
        head = orjson.loads(first)
    except orjson.JSONDecodeError:
        head = None
    if not isinstance(head, dict) or head.get("hilrt_bus_record") != FORMAT_VERSION:
        raise RecordError(f"{path}: not a hilrt bus recording (line 1 is no v{FORMAT_VERSION} header)")
    for n, line in enumerate(f, start=2):
        if not line.strip():
            continue
        try:
            rec = orjson.loads(line)
        except orjson.JSONDecodeError as exc:
            raise RecordError(f"{path}:{n}: not JSON ({exc})") from None
        if not isinstance(rec, dict) or "key" not in rec or not isinstance(rec.get("t"), int | float):
            raise RecordError(f"{path}:{n}: a record needs 'key' and 't'")
        yield rec


def _read_mcap(path: Path, f: IO[bytes]) -> Iterator[dict[str, Any]]:
    from mcap.exceptions import McapError
    from mcap.reader import make_reader

    try:
        reader = make_reader(f)
        if reader.get_header().profile != MCAP_PROFILE:
            raise RecordError(f"{path}: an MCAP file, but not a hilrt bus recording (profile is not 'hilrt')")
        # arrival order, as the JSON lines keep it (log times of one key can tie)
        for _schema, channel, message in reader.iter_messages(log_time_order=False):
            rec: dict[str, Any] = {"key": channel.topic, "t": message.log_time / 1e9}
            enc = channel.metadata.get("zenoh_encoding", "")
            if channel.message_encoding == "json":
                try:
                    body = orjson.loads(message.data)
                except orjson.JSONDecodeError as exc:
                    raise RecordError(
                        f"{path}: message {message.sequence} on {channel.topic}: {exc}"
                    ) from None
                if _schema is not None and _schema.name == "hilrt.alive":
                    rec["alive"] = bool(body.get("alive"))
                    yield rec
                    continue
                rec.update(encoding=enc, payload=body)
            else:
                rec.update(encoding=enc, payload_b64=base64.b64encode(message.data).decode())
            if channel.metadata.get("hilrt_reply") == "true":
                rec["reply"] = True
            yield rec
    except McapError as exc:
        raise RecordError(f"{path}: unreadable MCAP ({exc})") from None
