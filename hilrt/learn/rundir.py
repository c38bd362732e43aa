"""The run directory: ``runs/<name>-<time>/`` with append-only records and an atomic checkpoint.

Layout (fields in docs/learning.md)::

    config.yaml         the resolved experiment (paths absolute, --seed/--generations/--workers applied)
    rollouts.jsonl      one line per finished rollout, appended and flushed as it arrives
    generations.jsonl   one line per finished generation, after its rollouts
    checkpoint.pkl      optimiser state + counters after the last finished generation (temp file + rename)
    best.json           the best executed rollout so far
    means.jsonl         one line per mean rollout (the optimiser's mean each generation, never told)
    checks.jsonl        perturbed replays of a generation's mean (``stop.robust``, never told)
    worlds.jsonl        the samples' runs in a perturbed generation's further worlds (``perturb.worlds``; their
                        mean cost over the worlds is what is told)
    policy.json         the run's policy: the optimiser's mean after the last finished generation (+ its rollout)
    failed_attempts.jsonl  failed rollouts that were run again (the attempt that counted is in rollouts.jsonl)
    status.json         running | finished | interrupted | failed, with the reason
    report/             figures written by ``hilrt report``

A crash can leave rollout lines of a generation that never finished (and, between the two appends, a
generation line without a checkpoint). :meth:`RunDir.truncate` drops everything after the checkpointed
generation, so a resumed run neither loses nor repeats a finished generation.
"""

from __future__ import annotations

import json
import os
import pickle
import time
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any

CHECKPOINT_VERSION = 1


def _atomic_write(path: Path, data: bytes) -> None:
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def read_jsonl(path: Path) -> Iterator[dict[str, Any]]:
    """The records of a JSONL file; a torn last line (a crash mid-write) is skipped."""
    if not path.exists():
        return
    with open(path, encoding="utf-8") as f:
        for line in f:
            line = line.strip()
            if not line:
                continue
            try:
                yield json.loads(line)
            except json.JSONDecodeError:
                continue


class RunDirBusy(RuntimeError):
    """Another process is running in this run directory."""

    exit_code = 2


class RunDir:
    """One run's directory. Create with :meth:`create`, reopen with :meth:`open`."""

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        self._files: dict[str, IO[str]] = {}
        self._lock: IO[str] | None = None

    @classmethod
    def create(cls, parent: Path, name: str, out: Path | None = None) -> RunDir:
        """A new directory ``parent/<name>-<YYYYmmdd-HHMMSS>`` (or ``out``); it must not hold a run yet."""
        if out is None:
            stamp = time.strftime("%Y%m%d-%H%M%S")
            out = Path(parent) / f"{name}-{stamp}"
            n = 1
            while out.exists():
                n += 1
                out = Path(parent) / f"{name}-{stamp}-{n}"
        out = Path(out)
        if (out / "checkpoint.pkl").exists() or (out / "rollouts.jsonl").exists():
            raise FileExistsError(f"{out} already holds a run; continue it with --resume {out}")
        out.mkdir(parents=True, exist_ok=True)
        return cls(out)

    @classmethod
    def open(cls, path: Path) -> RunDir:
        path = Path(path)
        if not (path / "config.yaml").exists():
            raise FileNotFoundError(f"{path} is not a run directory (no config.yaml)")
        return cls(path)

    # paths
    @property
    def config_path(self) -> Path:
        return self.path / "config.yaml"

    @property
    def rollouts_path(self) -> Path:
        return self.path / "rollouts.jsonl"

    @property
    def generations_path(self) -> Path:
        return self.path / "generations.jsonl"

    @property
    def checkpoint_path(self) -> Path:
        return self.path / "checkpoint.pkl"

    @property
    def best_path(self) -> Path:
        return self.path / "best.json"

    @property
    def means_path(self) -> Path:
        return self.path / "means.jsonl"

    @property
    def checks_path(self) -> Path:
        return self.path / "checks.jsonl"

    @property
    def worlds_path(self) -> Path:
        return self.path / "worlds.jsonl"

    @property
    def policy_path(self) -> Path:
        return self.path / "policy.json"

    @property
    def failed_attempts_path(self) -> Path:
        return self.path / "failed_attempts.jsonl"

    @property
    def status_path(self) -> Path:
        return self.path / "status.json"

    # writing
    def write_config(self, text: str) -> None:
        _atomic_write(self.config_path, text.encode())

    def _append(self, path: Path, record: dict[str, Any]) -> None:
        f = self._files.get(path.name)
        if f is None:
            f = self._files[path.name] = open(path, "a", encoding="utf-8")  # noqa: SIM115 - kept open, closed by close()
        f.write(json.dumps(record, separators=(",", ":")) + "\n")
        f.flush()

    def append_rollout(self, record: dict[str, Any]) -> None:
        self._append(self.rollouts_path, record)

    def append_generation(self, record: dict[str, Any]) -> None:
        self._append(self.generations_path, record)

    def append_mean(self, record: dict[str, Any]) -> None:
        self._append(self.means_path, record)

    def append_check(self, record: dict[str, Any]) -> None:
        self._append(self.checks_path, record)

    def append_world(self, record: dict[str, Any]) -> None:
        self._append(self.worlds_path, record)

    def append_failed_attempt(self, record: dict[str, Any]) -> None:
        self._append(self.failed_attempts_path, record)

    def write_policy(self, policy: dict[str, Any]) -> None:
        _atomic_write(self.policy_path, (json.dumps(policy, indent=2) + "\n").encode())

    def save_checkpoint(self, state: dict[str, Any]) -> None:
        """Atomically replace the checkpoint (temp file, fsync, rename)."""
        state = {"version": CHECKPOINT_VERSION, **state}
        _atomic_write(self.checkpoint_path, pickle.dumps(state, protocol=pickle.HIGHEST_PROTOCOL))

    def write_best(self, best: dict[str, Any]) -> None:
        _atomic_write(self.best_path, (json.dumps(best, indent=2) + "\n").encode())

    def write_status(self, status: str, **extra: Any) -> None:
        record = {"status": status, "time": time.strftime("%Y-%m-%dT%H:%M:%S%z"), **extra}
        _atomic_write(self.status_path, (json.dumps(record, indent=2) + "\n").encode())

    def lock(self) -> None:
        """Hold ``.lock`` for as long as this object lives (released by the kernel on a crash or kill -9);
        raises :class:`RunDirBusy` when another process runs in this directory."""
        import fcntl

        if self._lock is not None:
            return
        f = open(self.path / ".lock", "a+")  # noqa: SIM115 - held until unlock()
        try:
            fcntl.flock(f.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            f.seek(0)
            pid = f.read().strip() or "?"
            f.close()
            raise RunDirBusy(f"{self.path} is in use by another hilrt run (pid {pid})") from None
        f.seek(0)
        f.truncate()
        f.write(str(os.getpid()))
        f.flush()
        self._lock = f

    def unlock(self) -> None:
        if self._lock is not None:
            self._lock.close()
            self._lock = None

    # reading
    def load_checkpoint(self) -> dict[str, Any] | None:
        if not self.checkpoint_path.exists():
            return None
        with open(self.checkpoint_path, "rb") as f:
            state = pickle.load(f)
        if state.get("version") != CHECKPOINT_VERSION:
            raise ValueError(
                f"{self.checkpoint_path}: checkpoint version {state.get('version')} not supported"
            )
        return state

    def rollouts(self) -> list[dict[str, Any]]:
        return list(read_jsonl(self.rollouts_path))

    def means(self) -> list[dict[str, Any]]:
        return list(read_jsonl(self.means_path))

    def policy(self) -> dict[str, Any] | None:
        if not self.policy_path.exists():
            return None
        return json.loads(self.policy_path.read_text())

    def generations(self) -> list[dict[str, Any]]:
        return list(read_jsonl(self.generations_path))

    def status(self) -> dict[str, Any]:
        if not self.status_path.exists():
            return {}
        return json.loads(self.status_path.read_text())

    def truncate(self, generations_done: int) -> None:
        """Keep only records of generations ``< generations_done`` (rewritten atomically)."""
        self.close()
        for path in (
            self.rollouts_path,
            self.generations_path,
            self.means_path,
            self.checks_path,
            self.worlds_path,
            self.failed_attempts_path,
        ):
            if not path.exists():
                continue
            kept = [r for r in read_jsonl(path) if int(r.get("generation", -1)) < generations_done]
            text = "".join(json.dumps(r, separators=(",", ":")) + "\n" for r in kept)
            _atomic_write(path, text.encode())

    def close(self) -> None:
        for f in self._files.values():
            f.close()
        self._files.clear()
