"""The seam between the runner and an optimiser plugin: :class:`Optimizer`.

Values told to an optimiser are costs (minimised). A plugin that needs positive rewards (GrouPS, PoWER)
transforms them itself.
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import numpy as np


@runtime_checkable
class Optimizer(Protocol):
    """Ask/tell black-box optimiser over a normalised parameter space.

    ``ask()`` returns an array, shape (popsize, d); ``tell(x, costs)`` takes the same rows and an array,
    shape (popsize,). ``best`` is (x, cost) of the best rollout told so far. ``state_dict`` must be
    JSON/pickle-able and restore the exact random state, so a resumed run continues identically.
    ``diagnostics()`` returns per-generation values worth recording (σ, GrouPS's α matrix, …).
    """

    popsize: int

    def ask(self) -> np.ndarray: ...

    def tell(self, x: np.ndarray, costs: np.ndarray) -> None: ...

    @property
    def best(self) -> tuple[np.ndarray, float]: ...

    def state_dict(self) -> dict[str, Any]: ...

    def load_state_dict(self, state: dict[str, Any]) -> None: ...

    def diagnostics(self) -> dict[str, Any]: ...
