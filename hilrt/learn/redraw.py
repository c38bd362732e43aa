"""Rejection sampling of the optimiser's samples: a sample whose plan the validator rejects is drawn again.

A rejected plan never moves the arms (hilrt.motion.validation), so a sample that would be rejected costs
nothing but its check; telling the optimiser its penalty instead spends one of the generation's λ places on
a throw that never happened. With 54 parameters and σ0 = 1 a third of CMA-ES's samples are rejected (mostly
the grippers drifting apart while they hold the ball), in the first generations up to 10 of 15, and those
penalised samples enter the weighted recombination. Redrawing them from the same distribution (pycma's own
``ask_and_eval`` does the same for infeasible solutions) keeps every told sample a throw. A sample still
rejected after ``max_tries`` redraws is told with its penalty, as before, so the optimiser can climb back
towards the feasible plans.

>>> import numpy as np
>>> rng = np.random.default_rng(0)
>>> x = np.array([[2.0], [0.5], [3.0]])
>>> x, n = redraw_rejected(x, lambda r: r[0] < 1.0, lambda i: rng.uniform(0.0, 1.0, 1), max_tries=5)
>>> bool((x < 1.0).all()), n
(True, 2)
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np


def redraw_rejected(
    x: np.ndarray,
    feasible: Callable[[np.ndarray], bool],
    redraw: Callable[[int], np.ndarray],
    max_tries: int,
) -> tuple[np.ndarray, int]:
    """Replace the rows ``feasible`` rejects by new draws, row by row in order.

    Args:
        x: array, shape (n, d), the optimiser's pending samples (not modified).
        feasible: row (shape (d,)) → whether its plan passes the validation.
        redraw: i → a new draw for row i of the pending batch, shape (d,) (the optimiser's ``redraw``).
        max_tries: redraws per row at most; a row still rejected then is kept (told with its penalty).

    Returns:
        (x, redraws): the batch, array shape (n, d), and how many redraws were made.
    """
    out = np.array(x, dtype=float, copy=True)
    n = 0
    for i in range(out.shape[0]):
        tries = 0
        while tries < max_tries and not feasible(out[i]):
            out[i] = np.asarray(redraw(i), dtype=float)
            tries += 1
        n += tries
    return out, n
