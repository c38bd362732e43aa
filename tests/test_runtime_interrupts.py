"""A SIGTERM/Ctrl-C whose handler raises lands between two loop callbacks, never half-way through one
(hilrt.runtime.interrupts; the cause of a traceback in tests/test_dxl_sigterm.py under load)."""

from __future__ import annotations

import asyncio
import os
import signal
from collections.abc import Callable, Iterator

import pytest

from hilrt.runtime.interrupts import interrupts_between_callbacks
from hilrt.runtime.virtual_loop import VirtualTimeLoop


def _raise(signum: int, frame: object) -> None:
    raise KeyboardInterrupt(f"signal {signum}")


@pytest.fixture
def sigterm_raises() -> Iterator[None]:
    old = signal.signal(signal.SIGTERM, _raise)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, old)


def _interrupted_write(loop: asyncio.AbstractEventLoop, state: list[str]) -> asyncio.Future[None]:
    """A callback that is signalled half-way through (as a transport's write callback can be)."""

    def write() -> None:
        state.append("start")
        os.kill(os.getpid(), signal.SIGTERM)
        state.append("end")  # the half a mid-callback KeyboardInterrupt would skip

    done: asyncio.Future[None] = loop.create_future()
    loop.call_soon(write)
    loop.call_later(30.0, done.set_result, None)  # never reached: the interrupt ends the run first
    return done


LOOPS: dict[str, Callable[[], asyncio.AbstractEventLoop]] = {
    "hilrt": VirtualTimeLoop,
    "asyncio": asyncio.SelectorEventLoop,
}


@pytest.mark.parametrize("make_loop", LOOPS.values(), ids=LOOPS.keys())
def test_the_interrupt_waits_for_the_callback_to_finish(
    sigterm_raises: None, make_loop: Callable[[], asyncio.AbstractEventLoop]
) -> None:
    loop, state = make_loop(), []
    try:
        done = _interrupted_write(loop, state)
        with pytest.raises(KeyboardInterrupt), interrupts_between_callbacks(loop):
            loop.run_until_complete(done)
        assert state == ["start", "end"]
        assert not done.done()  # the run was interrupted, not finished
    finally:
        loop.close()
    # the caller's handlers are back: SIGTERM raises in place again, SIGINT is Ctrl-C's default
    assert signal.getsignal(signal.SIGTERM) is _raise
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


def test_without_it_the_interrupt_cuts_the_callback_short(sigterm_raises: None) -> None:
    """The baseline the helper exists for: Python raises at the next bytecode, inside the callback."""
    loop, state = VirtualTimeLoop(), []
    try:
        done = _interrupted_write(loop, state)
        with pytest.raises(KeyboardInterrupt):
            loop.run_until_complete(done)
        assert state == ["start"]
    finally:
        loop.close()


def test_an_ignored_signal_stays_ignored() -> None:
    """A process-pool worker ignores SIGINT: the helper must not turn it back on."""
    old = signal.signal(signal.SIGINT, signal.SIG_IGN)
    loop = VirtualTimeLoop()
    try:
        with interrupts_between_callbacks(loop):
            assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
            os.kill(os.getpid(), signal.SIGINT)
            loop.run_until_complete(asyncio.sleep(0))
        assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
    finally:
        loop.close()
        signal.signal(signal.SIGINT, old)
