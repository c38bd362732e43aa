"""The throw policy: normalised parameter vector ⇄ both arms' joint trajectories (seed §4.1, §4.3).

``ThrowPolicy.from_config(cfg)`` fits one DMP per throwing joint to the demonstration and builds the codec:

- ``mirrored`` (the seed's 54): one parameter set drives both arms; the right arm is the left mirrored
  (``robot_model.MIRROR``). The demonstration's left arm and mirrored right arm are averaged before fitting.
- ``per_arm`` (108): one set per arm (for GrouPS and its per-arm figures), groups ``left``/``right``.

From parameters to motion: each throwing joint j starts at its delay (relative to the first throwing joint;
negative delays shift the others later so nothing starts before t = 0), holds its start angle until then and
follows its DMP (start angle y0, end angle g, weights, the duration τ_j fitted from the demo) afterwards;
the pan is constant; the other joints stay at ``robot.fixed_pose`` (mirrored for the right arm). Trajectories
are sampled at ``runtime.rate_hz`` (250 Hz) until the last joint's DMP has run its τ.

Normalisation: x = p / scale per slice (docs/motion.md has the table and the reasons): delays 0.02 s
(per-arm: 5 ms), start/end angles 0.05 rad, weights the change that moves the joint's path by ≤ 0.02 rad; and
every angle or weight scale (the pan's too) is capped so that one unit moves the two grippers' hold points apart
by at most ``hold_step`` = HOLD_BUDGET · robot.hold_tolerance / √n (n: the hold-sensitive parameters), from
the hold sensitivity measured over the demonstration's hold phase. Bounds: delays [−0.25, 0.5] s, angles the
joints' limits, weights ±(3·max|w_demo| + 20 scales). ``policy.scales`` overrides any scale by slice name
(``weights.joint2``, ``left.pan``), bare name (``pan``), ``kind.joint`` or kind (``weights``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hilrt.config.schema import ExperimentConfig, PolicyConfig, RobotConfig
from hilrt.motion import robot_model as rm
from hilrt.motion.codec import Layout, build_layout, check_scale_keys, resolve_scale
from hilrt.motion.demonstration import Demonstration, load_demonstration
from hilrt.motion.dmp import DMP, Operator, rollout_batch
from hilrt.motion.validation import UNITS, Violation, hold_points, release_index, validate
from hilrt.motion.waypoints import plan_waypoints
from hilrt.types import SIDES, Trajectory, WaypointPlan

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
ONSET_FRACTION = 0.05
ONSET_MIN = 0.005
"""A joint's movement starts where it first leaves its initial angle by 5 % of its range (≥ 5 mrad)."""


@dataclass(frozen=True)
class JointFit:
    """The DMP of one throwing joint of one arm (or of the mirrored pair), fitted to the demonstration."""

    joint: str
    onset: float  # s from the demo's start
    tau: float  # s
    y0: float
    goal: float
    weights: np.ndarray  # (n_basis,)
    goal_scaled: bool


@dataclass(frozen=True)
class PlanResult:
    """What :meth:`ThrowPolicy.plan` returns.

    Attributes:
        plan: the waypoint plan to execute, or None when validation rejected it.
        trajectories: side -> decoded trajectory at the control rate (always present).
        violation: the first violation, or None.
    """

    plan: WaypointPlan | None
    trajectories: dict[str, Trajectory]
    violation: Violation | None

    @property
    def valid(self) -> bool:
        return self.violation is None


def onset_index(y: np.ndarray) -> int:
    """First sample where ``y`` leaves its initial angle (median of the first 5 samples) by 5 % of its range."""
    y0 = float(np.median(y[:5]))
    thr = max(ONSET_FRACTION * float(np.ptp(y)), ONSET_MIN)
    moved = np.abs(y - y0) > thr
    if not np.any(moved):
        return 0
    i = int(np.argmax(moved))
    # back up to where it was still within a fifth of the threshold: the DMP should start at rest
    still = np.abs(y[:i] - y0) <= thr / 5
    return int(np.nonzero(still)[0][-1]) if np.any(still) else 0


SMOOTH_SIGMA = 0.008
"""s: the demonstration is low-pass filtered (zero-phase Gaussian) before fitting, so encoder noise does not
enter the second derivative in f_target (seed eq. 2.9) nor the start angle."""


def smooth(t: np.ndarray, y: np.ndarray, sigma: float = SMOOTH_SIGMA) -> np.ndarray:
    """Zero-phase Gaussian low-pass of ``y`` (shape (n,)) sampled at ``t``; edges reflected."""
    dt = float(np.median(np.diff(t)))
    k = sigma / dt
    if k < 0.5:
        return np.asarray(y, dtype=float).copy()
    r = int(np.ceil(3 * k))
    w = np.exp(-0.5 * (np.arange(-r, r + 1) / k) ** 2)
    w /= w.sum()
    pad = np.concatenate([2 * y[0] - y[r:0:-1], y, 2 * y[-1] - y[-2 : -r - 2 : -1]])
    return np.convolve(pad, w, mode="valid")


def fit_joint(
    t: np.ndarray,
    y: np.ndarray,
    joint: str,
    template: DMP,
    duration_scale: float = 1.0,
    i0: int | None = None,
) -> JointFit:
    """Fit one joint's DMP from its movement onset (sample ``i0``, detected when None) to the demo's end."""
    i0 = onset_index(y) if i0 is None else int(i0)
    if t.size - i0 < 5:
        i0 = max(0, t.size - 5)
    ts = (t[i0:] - t[i0]) * duration_scale
    ys = smooth(t, y)[i0:]
    goal = float(np.mean(y[-5:]))
    d = DMP(
        template.n_basis,
        template.alpha_z,
        template.beta_z,
        template.x_end,
        template.overlap,
        template.method,
        template.ridge,
        template.scaling,
    ).fit(ts, ys, goal=goal)
    return JointFit(
        joint, float(t[i0]) * duration_scale, d.tau, d.y0, d.goal, d.weights.copy(), d.goal_scaled
    )


class ThrowPolicy:
    """Codec and decoder of the bimanual throw (see the module doc)."""

    def __init__(
        self,
        demo: Demonstration,
        robot_cfg: RobotConfig | None = None,
        policy_cfg: PolicyConfig | None = None,
        ball_radius: float = 0.13,
        rate: float = 250.0,
    ) -> None:
        self.robot_cfg = robot_cfg or RobotConfig()
        self.policy_cfg = policy_cfg or PolicyConfig()
        self.ball_radius = float(ball_radius)
        self.rate = float(rate)
        self.codec = self.policy_cfg.codec
        self.throwing = list(dict.fromkeys(self.robot_cfg.throwing_joints))
        if not self.throwing:
            raise ValueError("robot.throwing_joints is empty")
        self.arms: tuple[str, ...] = ("both",) if self.codec == "mirrored" else ("left", "right")
        self.template = DMP(self.policy_cfg.n_basis, method=self.policy_cfg.fit, ridge=self.policy_cfg.ridge)
        self.layout: Layout = build_layout(self.throwing, self.template.n_basis, self.arms)
        check_scale_keys(self.layout, self.policy_cfg.scales)
        self.fixed = {
            "left": np.asarray(self.robot_cfg.fixed_pose, dtype=float),
            "right": rm.mirror(np.asarray(self.robot_cfg.fixed_pose, dtype=float)),
        }
        self.demo = demo
        scale_t = 1.0
        if self.policy_cfg.duration is not None:
            scale_t = self.policy_cfg.duration / demo.duration
        self.fits: dict[str, dict[str, JointFit]] = {}
        self.demo_pan: dict[str, float] = {}
        # Onsets come from the mirrored average, so that in the per-arm codec both arms' DMPs cover the same
        # time span (their first joints both start at t = 0; the arms' asymmetry is in angles and weights).
        avg = 0.5 * (demo.q["left"] + rm.mirror(demo.q["right"]))
        onsets = {j: onset_index(avg[:, rm.JOINTS.index(j)]) for j in self.throwing}
        for arm in self.arms:
            q = avg if arm == "both" else demo.q[arm]
            self.fits[arm] = {
                j: fit_joint(demo.t, q[:, rm.JOINTS.index(j)], j, self.template, scale_t, onsets[j])
                for j in self.throwing
            }
            self.demo_pan[arm] = float(np.median(q[:, 0]))
        self._ops: dict[tuple[str, str], tuple[Operator, int]] = {}
        self._build_scales_bounds()
        self.x0 = self.encode(self._p0)

    # -- construction ------------------------------------------------------------------------------
    @classmethod
    def from_config(cls, cfg: ExperimentConfig, demo: Demonstration | None = None) -> ThrowPolicy:
        """The policy an experiment describes; loads ``cfg.demonstration.path`` (relative to the config file)
        unless ``demo`` is given."""
        if demo is None:
            demo = load_demonstration(cfg.resolve_path(cfg.demonstration.path), units=cfg.demonstration.units)
        return cls(demo, cfg.robot, cfg.policy, ball_radius=cfg.task.ball.radius, rate=cfg.runtime.rate_hz)

    def _operator(self, arm: str, joint: str) -> tuple[Operator, int]:
        key = (arm, joint)
        if key not in self._ops:
            f = self.fits[arm][joint]
            span = DELAY_BOUNDS[1] - DELAY_BOUNDS[0]
            n = int(np.ceil((f.tau + span) * self.rate)) + 2
            self._ops[key] = (self.template.operator(n, 1.0 / self.rate, f.tau), n)
        return self._ops[key]

    def _build_scales_bounds(self) -> None:
        dim = self.layout.dim
        p0, scale = np.zeros(dim), np.ones(dim)
        lo, hi = np.zeros(dim), np.zeros(dim)
        overrides = self.policy_cfg.scales
        for s in self.layout.specs:
            arm = s.arm
            sl = s.slice
            if s.kind == "delay":
                f, first = self.fits[arm][s.joint], self.fits[arm][self.throwing[0]]
                p0[sl] = f.onset - first.onset
                default = SCALES["delay"]
                lo[sl], hi[sl] = DELAY_BOUNDS
            elif s.kind == "pan":
                p0[sl] = self.demo_pan[arm]
                lo[sl], hi[sl] = rm.LOWER[0], rm.UPPER[0]
            elif s.kind in ("start", "end"):
                f = self.fits[arm][s.joint]
                p0[sl] = f.y0 if s.kind == "start" else f.goal
                k = rm.JOINTS.index(s.joint)
                lo[sl], hi[sl] = rm.LOWER[k], rm.UPPER[k]
            else:  # weights
                p0[sl] = self.fits[arm][s.joint].weights
        # How far one radian of each joint (both arms mirrored, or one arm alone) moves the two grippers' hold
        # points apart while the ball is held: the scales keep a unit step within the hold budget of that.
        self.hold_sensitivity = self._hold_sensitivity(p0)
        n_sensitive = sum(
            s.size
            for s in self.layout.specs
            if s.kind != "delay" and self.hold_sensitivity[(s.arm, s.joint)] > 1e-3
        )
        self.hold_step = HOLD_BUDGET * self.robot_cfg.hold_tolerance / np.sqrt(max(n_sensitive, 1))
        for s in self.layout.specs:
            sl = s.slice
            if s.kind == "delay":
                default = SCALES["delay"] * (PER_ARM_DELAY_FACTOR if self.codec == "per_arm" else 1.0)
            else:
                sens = self.hold_sensitivity[(s.arm, s.joint)]
                step = min(
                    SCALES[s.kind] if s.kind != "weights" else WEIGHT_STEP, self.hold_step / max(sens, 1e-9)
                )
                if s.kind == "weights":
                    f = self.fits[s.arm][s.joint]
                    op, _ = self._operator(s.arm, s.joint)
                    amp = abs(f.goal - f.y0) if f.goal_scaled else 1.0
                    reach = float(np.median(np.abs(op.C).max(axis=0)))
                    default = step / max(amp * reach, 1e-9)
                else:
                    default = step
            sc = resolve_scale(s, default, overrides)
            scale[sl] = sc
            if s.kind == "weights":
                w = 3.0 * float(np.abs(p0[sl]).max()) + 20.0 * sc
                lo[sl], hi[sl] = -w, w
        self._p0 = p0
        self.scales = scale
        self.lower = lo / scale
        self.upper = hi / scale

    def _hold_sensitivity(self, p0: np.ndarray) -> dict[tuple[str, str], float]:
        """m of hold-point separation per rad of each (arm, joint), worst over the demo's hold phase."""
        self.scales = np.ones(self.dim)
        t, q, n = self.decode_arrays(p0[None, :])
        ql, qr = q["left"][0, : n[0]], q["right"][0, : n[0]]
        k_rel = release_index(t[: n[0]], {"left": ql, "right": qr}, self.robot_cfg)
        idx = np.unique(np.linspace(0, max(k_rel, 1), 25).astype(int))
        ql, qr = ql[idx], qr[idx]

        def sep(a: np.ndarray, b: np.ndarray) -> np.ndarray:
            hl, hr, _ = hold_points(a, b, self.robot_cfg)
            return hl - hr

        base = sep(ql, qr)
        eps = 1e-4
        out = {}
        joints = list(dict.fromkeys(["joint1", *self.throwing]))
        for arm in self.arms:
            for j in joints:
                k = rm.JOINTS.index(j)
                a, b = ql.copy(), qr.copy()
                if arm in ("both", "left"):
                    a[:, k] += eps
                if arm in ("both", "right"):
                    b[:, k] += eps * (rm.MIRROR[k] if arm == "both" else 1.0)
                out[(arm, j)] = float(np.linalg.norm(sep(a, b) - base, axis=1).max() / eps)
        return out

    # -- the codec ---------------------------------------------------------------------------------
    @property
    def dim(self) -> int:
        return self.layout.dim

    @property
    def slices(self) -> dict[str, slice]:
        return self.layout.slices

    @property
    def names(self) -> list[str]:
        return self.layout.names

    @property
    def groups(self) -> dict[str, np.ndarray]:
        """Default groups: per arm (``left``/``right``) for the per-arm codec, per joint for the mirrored one."""
        return self.layout.groups_by("arm" if self.codec == "per_arm" else "joint")

    def groups_by(self, key: str) -> dict[str, np.ndarray]:
        """Parameter indices by ``"arm"``, ``"joint"``, ``"kind"`` or ``"slice"``."""
        return self.layout.groups_by(key)

    def physical(self, x: np.ndarray) -> np.ndarray:
        """Physical parameter values (s, rad, DMP weights) of normalised x; shape (..., dim)."""
        x = np.asarray(x, dtype=float)
        if x.shape[-1] != self.dim:
            raise ValueError(
                f"parameter vector must have {self.dim} entries ({self.codec}), not {x.shape[-1]}"
            )
        if not np.all(np.isfinite(x)):
            bad = int(np.nonzero(~np.isfinite(np.atleast_2d(x)))[1][0])
            raise ValueError(f"parameter vector has a non-finite value at index {bad} ({self.names[bad]})")
        return x * self.scales

    def params(self, x: np.ndarray) -> dict[str, float | np.ndarray]:
        """Named physical values of one vector: ``{"delay.joint3": 0.05, "weights.joint2": array(15), ...}``."""
        p = self.physical(x)
        return {s.name: (float(p[s.start]) if s.size == 1 else p[s.slice].copy()) for s in self.layout.specs}

    def encode(self, params: dict[str, float | np.ndarray] | np.ndarray) -> np.ndarray:
        """Normalised vector from physical values: a dict as :meth:`params` returns, or a flat vector (dim,)."""
        if isinstance(params, dict):
            missing = [s.name for s in self.layout.specs if s.name not in params]
            if missing:
                raise KeyError(f"missing parameter(s) {', '.join(missing)}")
            p = np.zeros(self.dim)
            for s in self.layout.specs:
                v = np.atleast_1d(np.asarray(params[s.name], dtype=float))
                if v.size != s.size:
                    raise ValueError(f"{s.name} needs {s.size} value(s), got {v.size}")
                p[s.slice] = v
        else:
            p = np.asarray(params, dtype=float)
            if p.shape != (self.dim,):
                raise ValueError(f"physical vector must have shape ({self.dim},), not {p.shape}")
        return p / self.scales

    def encode_demonstration(self, demo: Demonstration) -> np.ndarray:
        """Normalised vector of another demonstration, fitted like the policy's own (same scales)."""
        other = ThrowPolicy(demo, self.robot_cfg, self.policy_cfg, self.ball_radius, self.rate)
        return other.physical(other.x0) / self.scales

    def clip(self, x: np.ndarray) -> np.ndarray:
        return np.clip(x, self.lower, self.upper)

    # -- decoding ----------------------------------------------------------------------------------
    def decode(self, x: np.ndarray) -> dict[str, Trajectory]:
        """Both arms' 6-joint trajectories at the control rate for one normalised vector (dim,)."""
        x = np.asarray(x, dtype=float)
        if x.ndim != 1:
            raise ValueError(
                f"decode takes one vector of shape ({self.dim},); use decode_batch for {x.shape}"
            )
        return self.decode_batch(x[None, :])[0]

    def decode_batch(self, X: np.ndarray) -> list[dict[str, Trajectory]]:
        """:meth:`decode` of a population, shape (n, dim), vectorised over the population and joints."""
        t, q, n_valid = self.decode_arrays(X)
        out = []
        for i in range(q["left"].shape[0]):
            n = n_valid[i]
            tn = t[:n]  # one array for both arms (the planner checks they share their times)
            out.append({s: Trajectory(t=tn, q=q[s][i, :n], joint_names=rm.joint_names(s)) for s in SIDES})
        return out

    def decode_arrays(self, X: np.ndarray) -> tuple[np.ndarray, dict[str, np.ndarray], np.ndarray]:
        """The batched decoder's raw output: times (m,), side -> q (n, m, 6), and each row's sample count (n,)
        (rows shorter than m hold their last pose)."""
        P = np.atleast_2d(self.physical(X))
        n_pop = P.shape[0]
        sp = {s.name: s for s in self.layout.specs}
        rate = self.rate
        per_arm: dict[str, dict] = {}
        ends = np.zeros(n_pop)
        for arm in self.arms:
            pre = "" if arm == "both" else f"{arm}."
            delays = np.zeros((n_pop, len(self.throwing)))
            for k, j in enumerate(self.throwing[1:], start=1):
                delays[:, k] = P[:, sp[f"{pre}delay.{j}"].start]
            starts = delays - np.minimum(delays.min(axis=1, keepdims=True), 0.0)
            taus = np.array([self.fits[arm][j].tau for j in self.throwing])
            ends = np.maximum(ends, (starts + taus).max(axis=1))
            per_arm[arm] = {"starts": starts, "pre": pre}
        n_steps = np.round(ends * rate).astype(int) + 1
        m = int(n_steps.max())
        tk = np.arange(m) / rate
        q = {s: np.empty((n_pop, m, 6)) for s in SIDES}
        for arm in self.arms:
            pre, starts = per_arm[arm]["pre"], per_arm[arm]["starts"]
            base = np.broadcast_to(self.fixed["left" if arm == "both" else arm], (n_pop, m, 6)).copy()
            if "joint1" not in self.throwing:
                base[:, :, 0] = P[:, sp[f"{pre}pan"].start][:, None]
            for k, j in enumerate(self.throwing):
                op, n_op = self._operator(arm, j)
                y0 = P[:, sp[f"{pre}start.{j}"].start]
                g = P[:, sp[f"{pre}end.{j}"].start]
                w = P[:, sp[f"{pre}weights.{j}"].slice]
                y = rollout_batch(op, w, y0, g, self.fits[arm][j].goal_scaled)  # (n, n_op)
                u = (tk[None, :] - starts[:, k : k + 1]) * rate  # fractional index into y
                i0 = np.clip(np.floor(u).astype(int), 0, n_op - 2)
                fr = np.clip(u - i0, 0.0, 1.0)
                rows = np.arange(n_pop)[:, None]
                val = y[rows, i0] * (1.0 - fr) + y[rows, i0 + 1] * fr
                base[:, :, rm.JOINTS.index(j)] = np.where(u < 0, y0[:, None], val)
            for i in range(n_pop):  # hold the last pose after this row's end
                base[i, n_steps[i] :] = base[i, n_steps[i] - 1]
            if arm == "both":
                q["left"] = base
                q["right"] = base * rm.MIRROR
            else:
                q[arm] = base
        return tk, q, n_steps

    # -- planning ----------------------------------------------------------------------------------
    def top_speed_from(self, trajectories: dict[str, Trajectory]) -> float | None:
        """When the plan switches to top speed under ``policy.waypoint_timing`` (s on the decoded clock).

        ``throw``: at the top of the back-swing, the last reversal of the first throwing joint before its
        fastest moment (either arm, whichever is earlier); 0 if it has no back-swing. ``top_speed``: 0.
        ``dmp``: None (never).
        """
        mode = self.policy_cfg.waypoint_timing
        if mode == "dmp":
            return None
        if mode == "top_speed":
            return 0.0
        k = rm.JOINTS.index(self.throwing[0])
        out = np.inf
        for s in SIDES:
            tr = trajectories[s]
            if tr.t.size < 3:
                return 0.0
            v = np.gradient(tr.q[:, k], tr.t)
            peak = int(np.argmax(np.abs(v)))
            against = np.nonzero(v[:peak] * np.sign(v[peak]) <= 0.0)[0]
            out = min(out, float(tr.t[against[-1]]) if against.size else 0.0)
        return out

    def plan(self, x: np.ndarray, check: bool = True) -> PlanResult:
        """Decode, plan waypoints (``policy.waypoint_step``/``waypoint_dt``/``waypoint_timing``) and validate
        one vector."""
        traj = self.decode(x)
        plan = plan_waypoints(
            traj, self.policy_cfg.waypoint_step, self.policy_cfg.waypoint_dt, self.top_speed_from(traj)
        )
        violation = validate(plan, self.robot_cfg, self.ball_radius, rate=self.rate) if check else None
        return PlanResult(plan=None if violation else plan, trajectories=traj, violation=violation)

    def penalty(self, violation: Violation | None) -> float:
        """Cost of a rejected plan: ``policy.invalid_penalty`` + ``violation.excess``.

        ``excess`` sums, over the kinds of violation found anywhere in the motion, the worst excess in units of
        0.05 rad (position), 0.3 rad/s (velocity), 1 cm (hold distance) and 1 cm (collision penetration), so
        the cost keeps falling as a rejected plan gets closer to feasible. 0 for None.
        """
        if violation is None:
            return 0.0
        return float(self.policy_cfg.invalid_penalty + violation.excess)

    def __repr__(self) -> str:
        return f"ThrowPolicy(codec={self.codec!r}, dim={self.dim}, joints={self.throwing}, n_basis={self.template.n_basis})"


__all__ = ["UNITS", "JointFit", "PlanResult", "ThrowPolicy", "onset_index"]
