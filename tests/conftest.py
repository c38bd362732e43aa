"""Shared fixtures. Tests run from the repository root (pytest's rootdir)."""

from __future__ import annotations

import asyncio
import signal
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
CONFIGS = ROOT / "configs"

# A shell without job control starts background jobs with SIGINT ignored, and that disposition is inherited by
# every process the tests start: the Ctrl-C tests would then see an ignored SIGINT (a hang, not a failure of
# hilrt). Ctrl-C's default, as in a terminal; a caught signal is back to its default in the children (exec).
if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)


@pytest.fixture
def root() -> Path:
    return ROOT


@pytest.fixture
def configs_dir() -> Path:
    return CONFIGS


@pytest.fixture
def pm():
    """A plugin manager of the test's own with the installed plugins and the fakes (tests.learn_helpers)."""
    from tests.learn_helpers import fake_manager

    return fake_manager()


def pytest_asyncio_loop_factories(config: pytest.Config, item: pytest.Item) -> dict[str, object]:
    """Async tests run on hilrt's VirtualTimeLoop (what the learning workers use: exact virtual time).

    Tests marked ``every_loop`` run on each event loop users run: the VirtualTimeLoop, asyncio's default loop
    and uvloop where it is installed (the virtual clock's fallback there).
    """
    from hilrt.runtime.virtual_loop import VirtualTimeLoop

    loops: dict[str, object] = {"hilrt": VirtualTimeLoop}
    if item.get_closest_marker("every_loop") is not None:
        loops["asyncio"] = asyncio.SelectorEventLoop
        try:
            import uvloop
        except ImportError:
            pass
        else:
            loops["uvloop"] = uvloop.new_event_loop
    return loops
