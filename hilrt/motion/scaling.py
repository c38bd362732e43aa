"""The codec's normalisation and bounds: how far one unit of each parameter moves the throw (docs/motion.md).

x = p / scale per slice: delays 0.02 s (per-arm: 5 ms), start/end angles 0.05 rad, weights the change that
moves the joint's path by ≤ 0.02 rad; and every angle or weight scale (the pan's too) is capped so that one unit
moves the two grippers' hold points apart by at most ``hold_step`` = HOLD_BUDGET · robot.hold_tolerance / √n (n:
the hold-sensitive parameters), from the hold sensitivity measured over the demonstration's hold phase. Bounds:
delays [−0.25, 0.5] s, angles the joints' limits, weights ±(3·max|w_demo| + 20 scales).

The ``offsets`` codec: the shared block is scaled exactly as the mirrored codec (the same hold budget over the
same parameters), and each arm's offsets get OFFSET_FACTOR of the shared slice's step, capped by their own hold
budget (one arm moving alone opens the grip far more than both moving mirrored); offsets are bounded by
±OFFSET_RANGE of the shared slice's half-range.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from hilrt.motion import robot_model as rm
from hilrt.motion.layout import resolve_scale
from hilrt.motion.validation import hold_points, release_index

if TYPE_CHECKING:
    from hilrt.motion.policy import ThrowPolicy

SCALES = {"delay": 0.02, "pan": 0.003, "start": 0.05, "end": 0.05}
WEIGHT_STEP = 0.02
"""rad: one normalised unit of a weight moves its joint's path by at most this much."""
PER_ARM_DELAY_FACTOR = 0.25
"""Per-arm delays explore a quarter as far: one arm starting a joint 5 ms late already shifts its gripper."""
HOLD_BUDGET = 0.5
"""Fraction of ``robot.hold_tolerance`` that a σ = 1 step of all hold-sensitive parameters together may use: each
of the n parameters that move the grippers apart gets a per-unit budget of that / √n (independent steps add in
quadrature), so its scale moves the hold points at most that far."""
DELAY_BOUNDS = (-0.25, 0.5)
OFFSET_FACTOR = 0.15
"""``offsets`` codec: one unit of an arm's offset is this fraction of the shared slice's unit (before the cap)."""
OFFSET_HOLD_BUDGET = 0.2
"""``offsets`` codec: the hold budget (fraction of ``robot.hold_tolerance``) that a σ = 1 step of all the offsets
together may use. Measured on the shipped demonstration (offsets ~ N(0, 1.2²) alone, 60 samples): 0.5 rejects
47/60 plans on the hold distance, 0.25 rejects 11/60, 0.2 with OFFSET_FACTOR 0.15 rejects 1/60."""
OFFSET_RANGE = 0.25
"""``offsets`` codec: an offset is bounded by ± this fraction of the shared slice's half-range."""


@dataclass(frozen=True)
class Normalisation:
    """What :func:`normalisation` computes for a policy's layout, all shape (dim,) but the dicts."""

    p0: np.ndarray  # the demonstration's physical parameters
    scale: np.ndarray
    lower: np.ndarray  # normalised
    upper: np.ndarray
    hold_sensitivity: dict[tuple[str, str], float]  # m of hold-point separation per rad of (arm, joint)
    hold_step: float  # m per unit of a shared (or mirrored / per-arm) parameter
    hold_step_offsets: float | None  # m per unit of an offset (``offsets`` codec)


def _physical_p0_and_bounds(policy: ThrowPolicy) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    dim = policy.layout.dim
    p0, lo, hi = np.zeros(dim), np.zeros(dim), np.zeros(dim)
    for s in policy.layout.specs:
        if policy.is_offset(s):
            continue  # offsets start at 0; bounds after the shared block's
        arm, sl = s.arm, s.slice
        if s.kind == "delay":
            f, first = policy.fits[arm][s.joint], policy.fits[arm][policy.throwing[0]]
            p0[sl] = f.onset - first.onset
            lo[sl], hi[sl] = DELAY_BOUNDS
        elif s.kind == "pan":
            p0[sl] = policy.demo_pan[arm]
            lo[sl], hi[sl] = rm.LOWER[0], rm.UPPER[0]
        elif s.kind in ("start", "end"):
            f = policy.fits[arm][s.joint]
            p0[sl] = f.y0 if s.kind == "start" else f.goal
            k = rm.JOINTS.index(s.joint)
            lo[sl], hi[sl] = rm.LOWER[k], rm.UPPER[k]
        else:  # weights: bounds need the scale, set in normalisation()
            p0[sl] = policy.fits[arm][s.joint].weights
    return p0, lo, hi


def hold_sensitivity(policy: ThrowPolicy, p0: np.ndarray) -> dict[tuple[str, str], float]:
    """m of hold-point separation per rad of each (arm, joint), worst over the demonstration's hold phase.

    ``arm`` "both" moves both arms mirrored, "left"/"right" one arm alone (in the ``offsets`` codec the right arm's
    offsets are in the mirrored frame; the magnitude is the same)."""
    t, q, n = policy.decode_physical(p0[None, :])
    ql, qr = q["left"][0, : n[0]], q["right"][0, : n[0]]
    k_rel = release_index(t[: n[0]], {"left": ql, "right": qr}, policy.robot_cfg)
    idx = np.unique(np.linspace(0, max(k_rel, 1), 25).astype(int))
    ql, qr = ql[idx], qr[idx]

    def sep(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        hl, hr, _ = hold_points(a, b, policy.robot_cfg)
        return hl - hr

    base = sep(ql, qr)
    eps = 1e-4
    out = {}
    joints = list(dict.fromkeys(["joint1", *policy.throwing]))
    for arm in policy.arms:
        for j in joints:
            k = rm.JOINTS.index(j)
            a, b = ql.copy(), qr.copy()
            if arm in ("both", "left"):
                a[:, k] += eps
            if arm in ("both", "right"):
                b[:, k] += eps * (rm.MIRROR[k] if arm == "both" else 1.0)
            out[(arm, j)] = float(np.linalg.norm(sep(a, b) - base, axis=1).max() / eps)
    return out


def normalisation(policy: ThrowPolicy) -> Normalisation:
    """Scales and bounds of every slice of ``policy.layout`` (see the module doc); ``policy.policy_cfg.scales``
    overrides any scale by slice name."""
    p0, lo, hi = _physical_p0_and_bounds(policy)
    specs = policy.layout.specs
    sens = hold_sensitivity(policy, p0)
    tol = policy.robot_cfg.hold_tolerance

    def n_sensitive(offsets: bool) -> int:
        return sum(
            s.size
            for s in specs
            if s.kind != "delay" and policy.is_offset(s) == offsets and sens[(s.arm, s.joint)] > 1e-3
        )

    hold_step = HOLD_BUDGET * tol / np.sqrt(max(n_sensitive(False), 1))
    hold_step_off = (
        OFFSET_HOLD_BUDGET * tol / np.sqrt(max(n_sensitive(True), 1)) if policy.codec == "offsets" else None
    )
    scale = np.ones(policy.layout.dim)
    steps: dict[str, float] = {}  # shared slice name -> its step (rad; s for delays)
    shared_of: dict[str, object] = {}
    for s in specs:
        sl = s.slice
        offset = policy.is_offset(s)
        bare = policy.shared_name(s)
        if s.kind == "delay":
            step = SCALES["delay"] * (PER_ARM_DELAY_FACTOR if policy.codec == "per_arm" else 1.0)
            if offset:
                step = OFFSET_FACTOR * PER_ARM_DELAY_FACTOR * SCALES["delay"]
        else:
            base = SCALES[s.kind] if s.kind != "weights" else WEIGHT_STEP
            sn = max(sens[(s.arm, s.joint)], 1e-9)
            if offset:
                assert hold_step_off is not None
                step = min(OFFSET_FACTOR * steps[bare], hold_step_off / sn)
            else:
                step = min(base, hold_step / sn)
        if not offset:
            steps[s.name] = step
        if s.kind == "weights":
            f = policy.fits[s.arm if s.arm in policy.fits else "both"][s.joint]
            op, _ = policy.operator(s.arm if s.arm in policy.fits else "both", s.joint)
            amp = abs(f.goal - f.y0) if f.goal_scaled else 1.0
            reach = float(np.median(np.abs(op.C).max(axis=0)))
            default = step / max(amp * reach, 1e-9)
        else:
            default = step
        sc = resolve_scale(s, default, policy.policy_cfg.scales)
        scale[sl] = sc
        if s.kind == "weights" and not offset:
            w = 3.0 * float(np.abs(p0[sl]).max()) + 20.0 * sc
            lo[sl], hi[sl] = -w, w
        shared_of[s.name] = s
    if policy.codec == "offsets":
        shared = {s.name: s for s in specs if not policy.is_offset(s)}
        for s in specs:
            if policy.is_offset(s):
                t = shared[policy.shared_name(s)]
                half = OFFSET_RANGE * 0.5 * (hi[t.slice] - lo[t.slice])
                lo[s.slice], hi[s.slice] = -half, half
    return Normalisation(p0, scale, lo / scale, hi / scale, sens, float(hold_step), hold_step_off)


__all__ = [
    "DELAY_BOUNDS",
    "HOLD_BUDGET",
    "OFFSET_FACTOR",
    "OFFSET_HOLD_BUDGET",
    "OFFSET_RANGE",
    "PER_ARM_DELAY_FACTOR",
    "SCALES",
    "WEIGHT_STEP",
    "Normalisation",
    "hold_sensitivity",
    "normalisation",
]
