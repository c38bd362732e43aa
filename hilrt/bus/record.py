"""Recording the bus to a file (MCAP by default, or JSON lines) and replaying it with the original timing.

A recording holds, in arrival order (the formats are in :mod:`hilrt.bus.record_files`):

- a sample: ``{"key": "hilrt/basketbot/arm/left/state", "t": <unix time received>, "encoding": "...",
  "payload": <the JSON message>}`` (``"payload_b64"`` instead for a payload that is not JSON);
- a liveliness change: ``{"key": "hilrt/basketbot/alive/runner/<run-id>", "t": …, "alive": true|false}``;
- a queryable's answer (config, best, status of each run, fetched when a run appears and after every
  generation): the same as a sample plus ``"reply": true``.

Replay republishes samples on their keys with their encodings, re-declares the liveliness tokens, and answers
the run queryables with the latest recorded reply or status, so ``hilrt monitor`` and reports work against a
past run. Commands (``hilrt/<robot>/cmd/…``) are recorded but never replayed.
"""

from __future__ import annotations

import base64
import logging
import queue
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import IO, Any

import orjson
import zenoh

from hilrt.bus import keys
from hilrt.bus.record_files import (
    FORMAT_VERSION,
    FORMATS,
    Format,
    RecordError,
    format_of,
    open_writer,
    read_records,
)
from hilrt.bus.session import BusSession

log = logging.getLogger(__name__)

__all__ = [
    "FORMATS",
    "FORMAT_VERSION",
    "RecordError",
    "Recorder",
    "Replayer",
    "extract_run",
    "read_recording",
]


class Recorder:
    """Write every sample under ``key`` (default ``hilrt/**``) to ``out``, until :meth:`close`.

    ``fmt``: ``"mcap"`` or ``"jsonl"``; by default from ``out``'s suffix (``.jsonl`` → JSON lines, else MCAP).
    """

    def __init__(
        self, bus: BusSession, out: Path | IO[bytes], key: str = f"{keys.ROOT}/**", fmt: Format | None = None
    ) -> None:
        self.bus = bus
        self._own = not hasattr(out, "write")
        if fmt is None:
            fmt = format_of(Path(out)) if self._own else "mcap"
        self.format = fmt
        self._f: IO[bytes] = open(out, "wb") if self._own else out  # type: ignore[arg-type]  # noqa: SIM115
        self._lock = threading.Lock()
        self.samples = 0
        self.replies = 0
        self.liveliness = 0
        self._runs: set[str] = set()
        self._closed = False
        self._queries: queue.Queue[str | None] = queue.Queue()
        self._out = open_writer(self._f, fmt, {"started": time.time(), "endpoints": bus.endpoints})
        self._querier = threading.Thread(target=self._query_loop, name="hilrt-bus-record-query", daemon=True)
        self._querier.start()
        bus.subscribe_raw(key, self._on_sample)
        bus._keep(
            bus.zenoh.liveliness().declare_subscriber(keys.alive_pattern(), self._on_alive, history=True)
        )

    def _write(self, obj: dict[str, Any]) -> None:
        with self._lock:
            if not self._closed:
                self._out.write(obj)

    @staticmethod
    def _payload(data: bytes) -> dict[str, Any]:
        try:
            return {"payload": orjson.loads(data)}
        except orjson.JSONDecodeError:
            return {"payload_b64": base64.b64encode(data).decode()}

    def _on_sample(self, sample: zenoh.Sample) -> None:
        key = str(sample.key_expr)
        data = sample.payload.to_bytes()
        rec = {"key": key, "t": time.time(), "encoding": str(sample.encoding), **self._payload(data)}
        self._write(rec)
        self.samples += 1
        info = keys.parse(key)
        if info["scope"] == "run":
            rid = info["run_id"]
            if rid not in self._runs:
                self._runs.add(rid)
                self._queries.put(rid)
            elif info["topic"] == "generation":
                self._queries.put(rid)

    def _on_alive(self, sample: zenoh.Sample) -> None:
        key = str(sample.key_expr)
        self._write({"key": key, "t": time.time(), "alive": sample.kind == zenoh.SampleKind.PUT})
        self.liveliness += 1
        info = keys.parse(key)
        if info.get("component") == "runner" and sample.kind == zenoh.SampleKind.PUT:
            self._runs.add(info["instance"])
            self._queries.put(info["instance"])

    def _query_loop(self) -> None:
        # gets block, so they run here rather than on a Zenoh callback thread
        while (rid := self._queries.get()) is not None:
            for topic in keys.RUN_QUERYABLES:
                try:
                    replies = self.bus.zenoh.get(keys.run_key(rid, topic), timeout=1.0)
                    for reply in replies:
                        if reply.ok is None:
                            continue
                        s = reply.ok
                        rec = {
                            "key": str(s.key_expr),
                            "t": time.time(),
                            "encoding": str(s.encoding),
                            "reply": True,
                        }
                        self._write(rec | self._payload(s.payload.to_bytes()))
                        self.replies += 1
                except Exception as exc:
                    if self._closed:
                        return
                    log.debug("record: query %s/%s: %s", rid, topic, exc)

    def flush(self) -> None:
        with self._lock:
            if not self._closed:
                self._out.flush()

    def close(self) -> None:
        self._queries.put(None)
        self._querier.join(timeout=3.0)
        with self._lock:
            if self._closed:
                return
            self._closed = True
            self._out.close()  # MCAP writes its summary and footer here
            if self._own:
                self._f.close()

    def __enter__(self) -> Recorder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def read_recording(path: Path) -> Iterator[dict[str, Any]]:
    """The records of a recording (MCAP or JSON lines) after its header (RecordError on anything malformed)."""
    return read_records(path)


def _data(rec: dict[str, Any]) -> bytes:
    if "payload_b64" in rec:
        return base64.b64decode(rec["payload_b64"])
    return orjson.dumps(rec.get("payload"))


class Replayer:
    """Republish a recording on ``bus`` (see the module docstring)."""

    def __init__(self, bus: BusSession, path: Path) -> None:
        self.bus = bus
        self.records = list(read_recording(path))
        self.records.sort(key=lambda r: r["t"])
        self.published = 0
        self.skipped_commands = 0
        self._answers: dict[str, tuple[bytes, str]] = {}
        self._tokens: dict[str, Any] = {}
        self._lock = threading.Lock()
        self._queryable = bus._keep(bus.zenoh.declare_queryable(f"{keys.ROOT}/{keys.RUN}/**", self._on_query))

    @property
    def duration(self) -> float:
        return self.records[-1]["t"] - self.records[0]["t"] if self.records else 0.0

    def _on_query(self, query: zenoh.Query) -> None:
        with query:
            sel = query.key_expr
            with self._lock:
                answers = list(self._answers.items())
            for key, (data, enc) in answers:
                if sel.intersects(zenoh.KeyExpr(key)):
                    query.reply(key, data, encoding=enc)

    def run(
        self,
        speed: float = 1.0,
        stop: threading.Event | None = None,
        sleep: Callable[[float], Any] = time.sleep,
    ) -> int:
        """Replay everything at ``speed`` × the original pace (``inf``: as fast as possible); returns the count."""
        if not self.records:
            return 0
        if not speed > 0:
            raise ValueError("speed must be positive")
        t_rec0 = self.records[0]["t"]
        t0 = time.monotonic()
        for rec in self.records:
            if stop is not None and stop.is_set():
                break
            due = t0 + (rec["t"] - t_rec0) / speed
            delay = due - time.monotonic()
            if delay > 0:
                sleep(delay)
            key = rec["key"]
            if "alive" in rec:
                self._liveliness(key, bool(rec["alive"]))
                continue
            if keys.parse(key).get("topic") == "command":
                self.skipped_commands += 1
                continue
            data = _data(rec)
            enc = rec.get("encoding") or "application/json"
            info = keys.parse(key)
            if rec.get("reply") or (info["scope"] == "run" and info["topic"] == "status"):
                with self._lock:
                    self._answers[key] = (data, enc)
                if rec.get("reply"):
                    continue
            self.bus.zenoh.put(key, data, encoding=enc, congestion_control=zenoh.CongestionControl.BLOCK)
            self.published += 1
        return self.published

    def _liveliness(self, key: str, alive: bool) -> None:
        if alive and key not in self._tokens:
            self._tokens[key] = self.bus._keep(self.bus.zenoh.liveliness().declare_token(key))
        elif not alive and key in self._tokens:
            self.bus.forget(self._tokens.pop(key))

    def close(self) -> None:
        for tok in self._tokens.values():
            self.bus.forget(tok)
        self._tokens.clear()
        self.bus.forget(self._queryable)


_ENVELOPE = ("kind", "run_id", "wall")


def extract_run(path: Path, run_id: str | None = None) -> dict[str, Any]:
    """What a recording holds about one run, shaped like a run directory's files.

    Returns ``{"run_id", "config": dict | None, "rollouts": [records], "generations": [records],
    "best": dict | None, "status": dict | None}``: rollout and generation records are the runner's own lines
    (``rollouts.jsonl``/``generations.jsonl``) as they were published, the latest of each id kept. With several
    runs in the recording ``run_id`` must name one (RecordError otherwise).
    """
    runs: dict[str, dict[str, Any]] = {}
    for rec in read_recording(path):
        info = keys.parse(rec["key"])
        payload = rec.get("payload")
        if info["scope"] != "run" or not isinstance(payload, dict):
            continue
        r = runs.setdefault(
            info["run_id"], {"config": None, "rollouts": {}, "generations": {}, "best": None, "status": None}
        )
        kind = payload.get("kind")
        body = {k: v for k, v in payload.items() if k not in _ENVELOPE}
        if kind == "config":
            r["config"] = payload.get("config")
        elif kind == "rollout" and "rollout_id" in body:
            r["rollouts"][int(body["rollout_id"])] = body
        elif kind == "generation" and "generation" in body:
            r["generations"][int(body["generation"])] = body.get("record") or body
        elif kind == "best":
            r["best"] = body
        elif kind == "status":
            r["status"] = body
    if not runs:
        raise RecordError(f"{path}: no run in this recording")
    if run_id is None:
        if len(runs) > 1:
            raise RecordError(f"{path} holds several runs ({', '.join(sorted(runs))}); choose one with --run")
        run_id = next(iter(runs))
    if run_id not in runs:
        raise RecordError(f"{path}: no run {run_id!r} (found {', '.join(sorted(runs))})")
    r = runs[run_id]
    return {
        "run_id": run_id,
        "config": r["config"],
        "rollouts": [r["rollouts"][k] for k in sorted(r["rollouts"])],
        "generations": [r["generations"][k] for k in sorted(r["generations"])],
        "best": r["best"],
        "status": r["status"],
    }
