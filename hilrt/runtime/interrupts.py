"""Ctrl-C and SIGTERM delivered between two of an event loop's callbacks, never inside one.

A Python signal handler that raises (``KeyboardInterrupt``: Ctrl-C's default, ``hilrt run``'s SIGTERM) raises at
whatever bytecode the main thread is running. Inside a loop callback that can be half-way through a library's
state change: pyserial-asyncio's ``_write_ready`` interrupted after ``os.write`` but before it trims its buffer
leaves the transport with an empty buffer still registered for writing, and the hold or torque-off written
while the rollout is cancelled then fails ("Write buffer should not be empty"). While
:func:`interrupts_between_callbacks` is active, the signal only wakes the loop (asyncio's
``add_signal_handler``) and the same handler is called as a callback of its own, so the ``KeyboardInterrupt``
leaves ``run_until_complete`` between callbacks, with every transport consistent.
"""

from __future__ import annotations

import asyncio
import contextlib
import signal
import threading
from collections.abc import Iterator

#: The signals whose Python handler is moved into the loop.
SIGNALS = (signal.SIGINT, signal.SIGTERM)


@contextlib.contextmanager
def interrupts_between_callbacks(loop: asyncio.AbstractEventLoop) -> Iterator[None]:
    """While active, SIGINT/SIGTERM call their Python handler as a callback of ``loop`` (not mid-callback).

    A no-op outside the main thread, for a signal whose disposition is ``SIG_IGN``/``SIG_DFL`` (a process-pool
    worker ignores SIGINT), and on loops without signal support. The handlers are restored on exit.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    moved: list[tuple[signal.Signals, object]] = []
    for sig in SIGNALS:
        handler = signal.getsignal(sig)
        if not callable(handler):
            continue
        try:
            loop.add_signal_handler(sig, handler, sig, None)
        except (NotImplementedError, RuntimeError):  # a loop without signal handling: the handler stays
            continue
        moved.append((sig, handler))
    try:
        yield
    finally:
        for sig, handler in moved:
            # remove_signal_handler resets the signal to its default; put the caller's handler back
            if not loop.is_closed():
                loop.remove_signal_handler(sig)
            signal.signal(sig, handler)  # type: ignore[arg-type]
