"""Errors that must not stop what is running (publishing telemetry, closing a dead port, stopping a child
process) are logged, not swallowed: :class:`DropLog` and :func:`logged`.

Each kind of drop is logged the first time at WARNING with the exception, then at most once per ``every``
seconds with how many were dropped since, so a publisher failing 250 times a second tells the user once instead
of flooding the log (or saying nothing, as ``contextlib.suppress(Exception)`` did).

>>> import logging
>>> d = DropLog(logging.getLogger("doctest"), every=60.0)
>>> d.drop("publish", ValueError("congested")), d.drop("publish", ValueError("congested")), d.count["publish"]
(True, False, 2)
"""

from __future__ import annotations

import contextlib
import logging
import threading
import time
from collections.abc import Iterator


class DropLog:
    """Rate-limited logging of dropped errors, per key (thread-safe).

    Args:
        logger: where to log. every: seconds between two messages of one key. level: the log level.
    """

    def __init__(self, logger: logging.Logger, every: float = 60.0, level: int = logging.WARNING) -> None:
        self.logger, self.every, self.level = logger, every, level
        self.count: dict[str, int] = {}
        self._last: dict[str, float] = {}
        self._since: dict[str, int] = {}
        self._lock = threading.Lock()

    def drop(self, key: str, exc: BaseException, what: str | None = None) -> bool:
        """Count one dropped error of ``key``; log it if it is the first or ``every`` s passed. Returns
        whether it was logged."""
        now = time.monotonic()
        with self._lock:
            self.count[key] = self.count.get(key, 0) + 1
            self._since[key] = self._since.get(key, 0) + 1
            last = self._last.get(key)
            if last is not None and now - last < self.every:
                return False
            n, self._since[key], self._last[key] = self._since[key], 0, now
        more = (
            f" ({n} since the last message)"
            if last is not None
            else f" (further ones: at most every {self.every:g} s)"
        )
        self.logger.log(self.level, "%s: %s: %r%s", key, what or "dropped", exc, more)
        return True


_DEFAULT: dict[str, DropLog] = {}


@contextlib.contextmanager
def logged(
    logger: logging.Logger, key: str, level: int = logging.WARNING, every: float = 60.0
) -> Iterator[None]:
    """Like ``contextlib.suppress(Exception)``, but the error is logged (rate-limited per logger and key)."""
    try:
        yield
    except Exception as exc:
        name = f"{logger.name}:{level}"
        d = _DEFAULT.get(name)
        if d is None:
            d = _DEFAULT[name] = DropLog(logger, every, level)
        d.drop(key, exc)


__all__ = ["DropLog", "logged"]
