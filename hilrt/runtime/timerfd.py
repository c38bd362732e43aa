"""Linux ``timerfd`` for the wall clock, through ctypes (``os.timerfd_create`` only exists from Python 3.13).

A timerfd armed with an absolute ``CLOCK_MONOTONIC`` deadline becomes readable when the deadline passes; the
event loop watches it with ``loop.add_reader``, so the wake-up comes from the kernel's high-resolution timer
instead of epoll's millisecond-rounded timeout. ``CLOCK_MONOTONIC`` is the clock behind ``time.monotonic()``
and ``loop.time()``, so deadlines are comparable as they are.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import sys

CLOCK_MONOTONIC = 1
TFD_NONBLOCK = 0o4000
TFD_CLOEXEC = 0o2000000
TFD_TIMER_ABSTIME = 1


class _Timespec(ctypes.Structure):
    _fields_ = [("tv_sec", ctypes.c_long), ("tv_nsec", ctypes.c_long)]


class _Itimerspec(ctypes.Structure):
    _fields_ = [("it_interval", _Timespec), ("it_value", _Timespec)]


_libc: ctypes.CDLL | None = None


def _lib() -> ctypes.CDLL:
    global _libc
    if _libc is None:
        if not sys.platform.startswith("linux"):
            raise OSError("timerfd needs Linux")
        lib = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        lib.timerfd_create.argtypes = [ctypes.c_int, ctypes.c_int]
        lib.timerfd_create.restype = ctypes.c_int
        lib.timerfd_settime.argtypes = [
            ctypes.c_int,
            ctypes.c_int,
            ctypes.POINTER(_Itimerspec),
            ctypes.POINTER(_Itimerspec),
        ]
        lib.timerfd_settime.restype = ctypes.c_int
        _libc = lib
    return _libc


def available() -> bool:
    """True when timerfd can be used here."""
    try:
        t = TimerFD()
    except OSError:
        return False
    t.close()
    return True


class TimerFD:
    """One non-blocking monotonic timerfd. ``arm(t)`` sets an absolute deadline (``time.monotonic`` seconds)."""

    def __init__(self) -> None:
        lib = _lib()
        fd = lib.timerfd_create(CLOCK_MONOTONIC, TFD_NONBLOCK | TFD_CLOEXEC)
        if fd < 0:
            err = ctypes.get_errno()
            raise OSError(err, f"timerfd_create: {os.strerror(err)}")
        self.fd = fd
        self._spec = _Itimerspec()
        self._settime = lib.timerfd_settime
        self._ref = ctypes.byref(self._spec)

    def arm(self, t: float) -> None:
        """Fire once at absolute monotonic time ``t`` (a time in the past fires at once)."""
        sec = int(t)
        nsec = int((t - sec) * 1e9)
        if sec <= 0 and nsec <= 0:  # all-zero would disarm the timer
            nsec = 1
        self._spec.it_value.tv_sec = sec
        self._spec.it_value.tv_nsec = nsec
        if self._settime(self.fd, TFD_TIMER_ABSTIME, self._ref, None) < 0:
            err = ctypes.get_errno()
            raise OSError(err, f"timerfd_settime: {os.strerror(err)}")

    def disarm(self) -> None:
        self._spec.it_value.tv_sec = 0
        self._spec.it_value.tv_nsec = 0
        self._settime(self.fd, 0, self._ref, None)

    def drain(self) -> int:
        """Consume the expiration count (0 if it has not fired)."""
        try:
            return int.from_bytes(os.read(self.fd, 8), sys.byteorder)
        except BlockingIOError:
            return 0

    def close(self) -> None:
        if self.fd >= 0:
            os.close(self.fd)
            self.fd = -1
