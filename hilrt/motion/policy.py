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
from hilrt.motion.demonstration import Demonstration, load_demonstration
from hilrt.motion.dmp import DMP, Operator, rollout_batch
from hilrt.motion.fitting import JointFit, fit_joint, onset_index, smooth
from hilrt.motion.layout import OFFSET_PREFIX, Layout, SliceSpec, build_layout, check_scale_keys

# The normalisation's constants live in hilrt.motion.scaling; re-exported for callers of this module.
from hilrt.motion.scaling import (
    DELAY_BOUNDS,
    normalisation,
)
from hilrt.motion.validation import UNITS, Violation, validate
from hilrt.motion.waypoints import plan_waypoints
from hilrt.types import SIDES, Trajectory, WaypointPlan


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
        self.arms: tuple[str, ...] = {
            "mirrored": ("both",),
            "per_arm": ("left", "right"),
            "offsets": ("both", "left", "right"),
        }[self.codec]
        self.template = DMP(self.policy_cfg.n_basis, method=self.policy_cfg.fit, ridge=self.policy_cfg.ridge)
        self.layout: Layout = build_layout(
            self.throwing, self.template.n_basis, self.arms, offsets=self.codec == "offsets"
        )
        # One arm's block (the mirrored layout): the order of every per-arm or offset block too.
        self.block: Layout = build_layout(self.throwing, self.template.n_basis, ("both",))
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
        for arm in ("both",) if self.codec == "offsets" else self.arms:  # offsets: fitted to the shared block
            q = avg if arm == "both" else demo.q[arm]
            self.fits[arm] = {
                j: fit_joint(demo.t, q[:, rm.JOINTS.index(j)], j, self.template, scale_t, onsets[j])
                for j in self.throwing
            }
            self.demo_pan[arm] = float(np.median(q[:, 0]))
        self._ops: dict[tuple[str, str], tuple[Operator, int]] = {}
        norm = normalisation(self)
        self.hold_sensitivity = norm.hold_sensitivity
        self.hold_step = norm.hold_step
        self.hold_step_offsets = norm.hold_step_offsets
        self.scales = norm.scale
        self.lower, self.upper = norm.lower, norm.upper
        self.x0 = self.encode(norm.p0)

    # -- construction ------------------------------------------------------------------------------
    @classmethod
    def from_config(cls, cfg: ExperimentConfig, demo: Demonstration | None = None) -> ThrowPolicy:
        """The policy an experiment describes; loads ``cfg.demonstration.path`` (relative to the config file)
        unless ``demo`` is given."""
        if demo is None:
            demo = load_demonstration(cfg.resolve_path(cfg.demonstration.path), units=cfg.demonstration.units)
        return cls(demo, cfg.robot, cfg.policy, ball_radius=cfg.task.ball.radius, rate=cfg.runtime.rate_hz)

    def operator(self, arm: str, joint: str) -> tuple[Operator, int]:
        """The batched DMP rollout operator of one fitted (arm, joint) and its length in samples."""
        key = (arm, joint)
        if key not in self._ops:
            f = self.fits[arm][joint]
            span = DELAY_BOUNDS[1] - DELAY_BOUNDS[0]
            n = int(np.ceil((f.tau + span) * self.rate)) + 2
            self._ops[key] = (self.template.operator(n, 1.0 / self.rate, f.tau), n)
        return self._ops[key]

    def is_offset(self, spec: SliceSpec) -> bool:
        """True for an arm's offset slice of the ``offsets`` codec."""
        return self.codec == "offsets" and spec.arm != "both"

    def shared_name(self, spec: SliceSpec) -> str:
        """The slice's name within one arm's block (``left.offset.start.joint2`` → ``start.joint2``)."""
        if spec.arm == "both":
            return spec.name
        rest = spec.name.split(".", 1)[1]
        return rest[len(OFFSET_PREFIX) :] if rest.startswith(OFFSET_PREFIX) else rest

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
        out: dict[str, float | np.ndarray] = {}
        if self.codec == "offsets":
            # Each arm's own values first (shared + its offsets, mirrored frame): what the figures per arm plot.
            for (side, _, _), B in zip(
                self._decode_blocks(p[None, :]), self._blocks_of(p[None, :]), strict=True
            ):
                for t in self.block.specs:
                    v = B[0, t.slice]
                    out[f"{side}.{t.name}"] = float(v[0]) if t.size == 1 else v.copy()
        out.update(
            {s.name: (float(p[s.start]) if s.size == 1 else p[s.slice].copy()) for s in self.layout.specs}
        )
        return out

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
        return self.decode_physical(np.atleast_2d(self.physical(X)))

    def _decode_blocks(self, P: np.ndarray) -> list[tuple[str, str, str]]:
        """(output, fit key, frame) per decoded block: output ``both`` (mirrored onto the right arm), ``left`` or
        ``right``; frame ``own`` (the arm's own angles) or ``mirrored`` (the left arm's frame)."""
        if self.codec == "mirrored":
            return [("both", "both", "mirrored")]
        if self.codec == "per_arm":
            return [("left", "left", "own"), ("right", "right", "own")]
        return [("left", "both", "mirrored"), ("right", "both", "mirrored")]

    def _blocks_of(self, P: np.ndarray) -> list[np.ndarray]:
        """The physical parameters of each decoded block, each (n, block dim) in :attr:`block`'s order."""
        k = self.block.dim
        if self.codec == "mirrored":
            return [P]
        if self.codec == "per_arm":
            return [P[:, :k], P[:, k : 2 * k]]
        shared = P[:, :k]
        return [shared + P[:, k : 2 * k], shared + P[:, 2 * k : 3 * k]]

    def decode_physical(self, P: np.ndarray) -> tuple[np.ndarray, dict[str, np.ndarray], np.ndarray]:
        """:meth:`decode_arrays` of physical parameters ``P`` (n, dim)."""
        P = np.atleast_2d(np.asarray(P, dtype=float))
        n_pop = P.shape[0]
        sp = {s.name: s for s in self.block.specs}
        rate = self.rate
        blocks = list(zip(self._decode_blocks(P), self._blocks_of(P), strict=True))
        starts_of: list[np.ndarray] = []
        ends = np.zeros(n_pop)
        for (_, fit_key, _), B in blocks:
            delays = np.zeros((n_pop, len(self.throwing)))
            for k, j in enumerate(self.throwing[1:], start=1):
                delays[:, k] = B[:, sp[f"delay.{j}"].start]
            starts = delays - np.minimum(delays.min(axis=1, keepdims=True), 0.0)
            taus = np.array([self.fits[fit_key][j].tau for j in self.throwing])
            ends = np.maximum(ends, (starts + taus).max(axis=1))
            starts_of.append(starts)
        n_steps = np.round(ends * rate).astype(int) + 1
        m = int(n_steps.max())
        tk = np.arange(m) / rate
        q = {s: np.empty((n_pop, m, 6)) for s in SIDES}
        for ((out, fit_key, frame), B), starts in zip(blocks, starts_of, strict=True):
            fixed = self.fixed["left" if frame == "mirrored" else out]
            base = np.broadcast_to(fixed, (n_pop, m, 6)).copy()
            if "joint1" not in self.throwing:
                base[:, :, 0] = B[:, sp["pan"].start][:, None]
            for k, j in enumerate(self.throwing):
                op, n_op = self.operator(fit_key, j)
                y0 = B[:, sp[f"start.{j}"].start]
                g = B[:, sp[f"end.{j}"].start]
                w = B[:, sp[f"weights.{j}"].slice]
                y = rollout_batch(op, w, y0, g, self.fits[fit_key][j].goal_scaled)  # (n, n_op)
                u = (tk[None, :] - starts[:, k : k + 1]) * rate  # fractional index into y
                i0 = np.clip(np.floor(u).astype(int), 0, n_op - 2)
                fr = np.clip(u - i0, 0.0, 1.0)
                rows = np.arange(n_pop)[:, None]
                val = y[rows, i0] * (1.0 - fr) + y[rows, i0 + 1] * fr
                base[:, :, rm.JOINTS.index(j)] = np.where(u < 0, y0[:, None], val)
            for i in range(n_pop):  # hold the last pose after this row's end
                base[i, n_steps[i] :] = base[i, n_steps[i] - 1]
            if out == "both":
                q["left"] = base
                q["right"] = base * rm.MIRROR
            elif frame == "mirrored":
                q[out] = base * rm.MIRROR if out == "right" else base
            else:
                q[out] = base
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


__all__ = ["UNITS", "JointFit", "PlanResult", "ThrowPolicy", "onset_index", "smooth"]
