"""Silence what C libraries print straight to a file descriptor, past Python's ``sys.stdout``/``sys.stderr``.

PyBullet prints its build banner to fd 2 on import and its URDF merge log to fd 1; either would land in the
middle of ``hilrt run``'s progress or corrupt JSON a benchmark prints on stdout.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator
from typing import TextIO


@contextlib.contextmanager
def silenced(stream: TextIO) -> Iterator[None]:
    """Point the descriptor behind ``stream`` at /dev/null for the block (a no-op when there is none, e.g.
    under pytest's capture).

    >>> import sys
    >>> with silenced(sys.stdout):
    ...     pass
    """
    try:
        fd = stream.fileno()
    except (AttributeError, OSError, ValueError):
        yield
        return
    stream.flush()
    saved, devnull = os.dup(fd), os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, fd)
        yield
    finally:
        os.dup2(saved, fd)
        os.close(saved)
        os.close(devnull)
