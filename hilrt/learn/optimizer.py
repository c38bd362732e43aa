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

    Optional methods the runner uses when a plugin has them:

    - ``redraw(i) -> array, shape (d,)``: a new draw in place of row ``i`` of the pending ``ask()``; the runner
      then tells the batch with it in that row (``policy.redraw_rejected``: a sample whose plan the validation
      rejects is drawn again).
    - ``on_learned() -> None``: called once, when the run's mean rollout first hits (the run has "learned"), or
      with ``on_learned.after: robust_checks`` when a hitting mean first passes its perturbed checks. Only the
      event is passed on, never the mean's cost.
    """

    popsize: int

    def ask(self) -> np.ndarray: ...

    def tell(self, x: np.ndarray, costs: np.ndarray) -> None: ...

    @property
    def best(self) -> tuple[np.ndarray, float]: ...

    def state_dict(self) -> dict[str, Any]: ...

    def load_state_dict(self, state: dict[str, Any]) -> None: ...

    def diagnostics(self) -> dict[str, Any]: ...
