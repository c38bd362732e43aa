"""How well the policy's DMPs reproduce a demonstration (seed §5.2, fig. 15): per throwing joint and arm, the
recorded trajectory against the DMP rollout of the demonstration's own parameters (x0), and the error.

The policy's trajectories start at the first throwing joint's movement onset (t = 0 there); the recording is
shifted by that onset so both share one time axis.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hilrt.motion import robot_model as rm
from hilrt.motion.demonstration import Demonstration
from hilrt.types import SIDES


@dataclass(frozen=True)
class JointFitError:
    """One arm's joint: RMS and max |recorded − DMP| over the DMP's span, rad."""

    side: str
    joint: str
    rms: float
    max: float

    @property
    def name(self) -> str:
        return f"{self.side}_{self.joint}"


@dataclass(frozen=True)
class DemoFit:
    """Recorded vs reproduced throwing joints.

    Attributes:
        t: array, shape (m,), s on the DMP's axis (0 = first onset).
        recorded: side -> array (m, k) of the k throwing joints, the demonstration resampled at ``t``.
        dmp: side -> array (m, k), the policy's trajectory at x0.
        joints: the k throwing joints. onset: s, where t = 0 lies in the recording.
        errors: per side and joint.
    """

    t: np.ndarray
    recorded: dict[str, np.ndarray]
    dmp: dict[str, np.ndarray]
    joints: tuple[str, ...]
    onset: float
    errors: tuple[JointFitError, ...]

    @property
    def worst(self) -> JointFitError:
        return max(self.errors, key=lambda e: e.rms)


def demo_fit(policy: object, demo: Demonstration) -> DemoFit:
    """Compare ``demo`` with ``policy`` (a :class:`~hilrt.motion.policy.ThrowPolicy` fitted to it) at x0."""
    joints = tuple(policy.throwing)  # type: ignore[attr-defined]
    fits = policy.fits  # type: ignore[attr-defined]
    onset = min(f.onset for arm in fits.values() for f in arm.values())
    traj = policy.decode(policy.x0)  # type: ignore[attr-defined]
    t = np.asarray(traj["left"].t, dtype=float)
    t = t[t + onset <= demo.t[-1]]
    cols = [rm.JOINTS.index(j) for j in joints]
    recorded, dmp, errors = {}, {}, []
    for side in SIDES:
        rec = np.stack([np.interp(t + onset, demo.t, demo.q[side][:, c]) for c in cols], axis=1)
        rep = np.asarray(traj[side].q, dtype=float)[: t.size][:, cols]
        recorded[side], dmp[side] = rec, rep
        d = rec - rep
        for k, j in enumerate(joints):
            errors.append(
                JointFitError(side, j, float(np.sqrt(np.mean(d[:, k] ** 2))), float(np.max(np.abs(d[:, k]))))
            )
    return DemoFit(t, recorded, dmp, joints, float(onset), tuple(errors))


__all__ = ["DemoFit", "JointFitError", "demo_fit"]
