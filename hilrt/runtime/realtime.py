"""Scheduling for the thread that runs the control loop (Linux): real-time priority (opt-in), a short slice.

ros2_control runs its controller manager under ``SCHED_FIFO`` (priority 50 by default) so that ordinary
processes cannot delay a tick. :func:`set_realtime_priority` does the same for the calling thread (the event
loop's); threads it starts afterwards inherit it. It needs root or ``CAP_SYS_NICE`` (or an ``rtprio`` limit in
``/etc/security/limits.conf``). The kernel's RT throttling (``sched_rt_runtime_us``, 95 % by default) keeps a
runaway loop from locking a core for good.

:func:`sched_slice` needs no privileges: it asks the fair scheduler (EEVDF) for a short time slice for the loop's
thread while an execution runs, so that its wake-ups preempt the running task instead of waiting for that
task's slice to end (docs/runtime.md, "Where the p99 goes").
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import platform
import struct
import sys
import threading
from collections.abc import Iterator

from hilrt.config import ConfigError


def set_realtime_priority(priority: int) -> None:
    """Put the calling thread under ``SCHED_FIFO`` at ``priority`` (1–99); ``0`` restores ``SCHED_OTHER``.

    Raises:
        ConfigError: the platform or the process's privileges do not allow it.
    """
    if not hasattr(os, "sched_setscheduler"):
        raise ConfigError("real-time scheduling is not available on this platform")
    if not 0 <= priority <= 99:
        raise ConfigError(f"real-time priority must be 0..99, not {priority}")
    policy = os.SCHED_FIFO if priority > 0 else os.SCHED_OTHER
    try:
        os.sched_setscheduler(0, policy, os.sched_param(priority))
    except PermissionError:
        raise ConfigError(
            f"no permission for SCHED_FIFO priority {priority}: run as root, grant CAP_SYS_NICE, or set an rtprio limit"
        ) from None


# -- the EEVDF slice (unprivileged) ---------------------------------------------------------------------------
_SYSCALLS = {"x86_64": (314, 315), "aarch64": (274, 275), "arm64": (274, 275)}
"""``sched_setattr``, ``sched_getattr`` syscall numbers (glibc wraps neither)."""
_ATTR = struct.Struct("=IIQiIQQQII")
"""``struct sched_attr`` (``SCHED_ATTR_SIZE_VER1``, 56 bytes): size, policy, flags, nice, priority, runtime,
deadline, period, util_min, util_max."""
_libc: ctypes.CDLL | None = None


def _syscall(index: int, *args: object) -> int:
    global _libc
    nr = _SYSCALLS.get(platform.machine())
    if nr is None or not sys.platform.startswith("linux"):
        return -1
    if _libc is None:
        _libc = ctypes.CDLL(None, use_errno=True)
    return int(_libc.syscall(nr[index], *args))


def _get_attr() -> tuple[int, ...] | None:
    buf = ctypes.create_string_buffer(_ATTR.size)
    if _syscall(1, 0, buf, _ATTR.size, 0) != 0:
        return None
    return _ATTR.unpack(buf.raw)


def _set_runtime(attr: tuple[int, ...], runtime_ns: int) -> bool:
    """``sched_setattr`` with ``attr`` (from :func:`_get_attr`) but the slice ``runtime_ns`` (0: the default)."""
    _size, policy, _flags, nice, prio, _rt, deadline, period, _umin, _umax = attr
    packed = _ATTR.pack(_ATTR.size, policy, 0, nice, prio, runtime_ns, deadline, period, 0, 0)
    return _syscall(0, 0, ctypes.create_string_buffer(packed, _ATTR.size), 0) == 0


_state = threading.local()
"""Per thread: ``blocks`` (open :func:`sched_slice` blocks), ``ours`` (the first of them set the slice)."""


@contextlib.contextmanager
def sched_slice(seconds: float | None) -> Iterator[bool]:
    """For the calling thread, ask the kernel for a time slice of ``seconds`` (EEVDF, Linux ≥ 6.12) inside the
    block, then the kernel's default again; yields whether the kernel took it.

    Under EEVDF a task's slice sets its virtual deadline: a waking task with a shorter slice than the running
    one's preempts it at once (``PREEMPT_SHORT``) instead of waiting for that task's slice to end (1.4 ms by
    default here). A control loop wakes every period for a short burst: exactly that case. Unprivileged: the
    policy (``SCHED_OTHER``) and nice stay; the kernel clamps the slice to 0.1–100 ms. Threads under another
    policy (``SCHED_FIFO``) are left alone. Threads started inside the block inherit the slice. Blocks open at
    the same time in one thread (two executions on one loop) share the first one's slice until the last one
    closes. On the way out the thread's attributes are read again, so a nice value set inside the block stays,
    and a thread moved to another policy inside it is left alone. ``None`` (or 0), another platform, an older
    kernel: nothing happens (yields False).
    """
    blocks = getattr(_state, "blocks", 0)
    if blocks == 0:
        attr = _get_attr() if seconds is not None and seconds > 0 else None
        _state.ours = (
            attr is not None
            and attr[1] == os.SCHED_OTHER
            and _set_runtime(attr, max(100_000, int(seconds * 1e9)))  # type: ignore[operator]
        )
    _state.blocks = blocks + 1
    try:
        yield bool(_state.ours)
    finally:
        _state.blocks -= 1
        if _state.blocks == 0 and _state.ours:
            _state.ours = False
            now = _get_attr()
            if now is not None and now[1] == os.SCHED_OTHER:
                _set_runtime(now, 0)
