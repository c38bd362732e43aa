"""``with device:`` for the devices of the seams (cameras, backends): :class:`Closes`.

Gymnasium's environments and LeRobot's devices close on leaving a ``with`` block; hilrt's cameras and backends do
the same, so a fault or Ctrl-C in the block still releases ports, render processes and simulator clients.
"""

from __future__ import annotations

from typing import Self


class Closes:
    """Mixin for a class with ``close()``: ``with obj as o:`` gives ``obj`` and calls ``close()`` on every path.

    >>> class Port(Closes):
    ...     closed = False
    ...     def close(self) -> None:
    ...         self.closed = True
    >>> with Port() as p:
    ...     pass
    >>> p.closed
    True
    """

    def close(self) -> None:  # pragma: no cover - every user defines it
        raise NotImplementedError

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
