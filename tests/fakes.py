"""Test-only doubles: the fake backend of :mod:`hilrt.testing.fakes` with switches that make a worker crash,
hang or raise once (to test the evaluators' retries) or fail every time. Registered as backend ``faulty``."""

from __future__ import annotations

import os
import time
from pathlib import Path

from hilrt.plugins import PluginSpec, hookimpl
from hilrt.testing.fakes import FakeBackend, FakeBackendOptions
from hilrt.types import WaypointPlan


class FaultyBackendOptions(FakeBackendOptions):
    crash_once: Path | None = None  # crash (os._exit) in prepare if this file does not exist yet; create it
    hang_once: Path | None = None  # hang in prepare if this file does not exist yet; create it
    raise_once: Path | None = None  # raise in prepare if this file does not exist yet; create it
    broken: bool = False  # every prepare raises (a backend that cannot run at all)
    broken_close: bool = False  # close() raises (a driver that fails to release its device)


def _first_time(path: Path | None) -> bool:
    """True for the first caller across processes (the file is created atomically)."""
    if path is None:
        return False
    try:
        os.close(os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY))
    except FileExistsError:
        return False
    return True


class FaultyBackend(FakeBackend):
    name = "faulty"
    options: FaultyBackendOptions

    async def prepare(self, plan: WaypointPlan) -> None:
        if _first_time(self.options.crash_once):
            os._exit(17)
        if _first_time(self.options.hang_once):
            time.sleep(3600)
        if _first_time(self.options.raise_once):
            raise RuntimeError("fake backend failed once")
        if self.options.broken:
            raise RuntimeError("fake backend cannot reach its hardware")
        await super().prepare(plan)

    def close(self) -> None:
        if self.options.broken_close:
            raise RuntimeError("fake backend failed to close")
        super().close()


@hookimpl
def hilrt_backends() -> list[PluginSpec]:
    return [PluginSpec("backend", "faulty", FaultyBackend, FaultyBackendOptions, "fake backend with faults")]
