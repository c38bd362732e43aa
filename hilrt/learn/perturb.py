"""Seeded perturbations of a rollout (``perturb:`` of an experiment): what varies between real throws.

:func:`draw` turns the configured amounts and a rollout's seed into a :class:`~hilrt.types.Perturbation`;
the backend applies it. The draw uses its own stream of the rollout's seed (``SeedSequence([seed, STREAM])``),
so perturbing a rollout does not change its other random choices, and the same rollout seed gives the same
perturbation on any worker.

>>> from hilrt.config.schema import PerturbConfig
>>> p = draw(PerturbConfig(ball_offset=0.01, servo_gain=0.1), seed=7)
>>> q = draw(PerturbConfig(ball_offset=0.01, servo_gain=0.1), seed=7)
>>> bool((p.ball_offset == q.ball_offset).all()), p.servo_gain == q.servo_gain, p.latency
(True, True, 0.0)
"""

from __future__ import annotations

import numpy as np

from hilrt.config.schema import PerturbConfig
from hilrt.types import Perturbation

STREAM = 0x5E7B
"""Second entry of the perturbation draw's seed sequence (any constant other streams do not use)."""


def draw(cfg: PerturbConfig, seed: int) -> Perturbation:
    """The perturbation of the rollout with ``seed``: ball offset ~ N(0, ball_offset²) per axis, gain and contact
    factors exp(N(0, amount²)) (log-normal, so a factor and its inverse are as likely), latency ~ U(0, latency),
    camera noise and the missed ticks' probability as configured (with a seed for the backend's per-tick draws).
    Every amount is drawn even when 0, so switching one off leaves the others' values unchanged."""
    rng = np.random.default_rng(np.random.SeedSequence([int(seed) & 0xFFFFFFFF, STREAM]))
    offset = rng.standard_normal(3) * cfg.ball_offset
    gain = float(np.exp(rng.standard_normal() * cfg.servo_gain))
    latency = float(rng.uniform(0.0, 1.0) * cfg.latency)
    k, d, mu = (float(v) for v in np.exp(rng.standard_normal(3) * cfg.contact))
    # drawn last, so the amounts above keep the values they had before missed_ticks existed
    tick_seed = int(rng.integers(0, 2**32))
    return Perturbation(
        ball_offset=offset,
        servo_gain=gain,
        latency=latency,
        contact_stiffness=k,
        contact_damping=d,
        friction=mu,
        camera_noise=float(cfg.camera_noise),
        missed_ticks=float(cfg.missed_ticks),
        tick_seed=tick_seed,
    )


__all__ = ["STREAM", "draw"]
