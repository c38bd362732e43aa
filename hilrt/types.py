"""Plain data shared by every layer: joint states, plans, ball observations, rollout results.

Layer 1 of hilrt (see docs/architecture.md): numpy arrays in frozen dataclasses, no I/O. Arrays are
float64 unless stated; shapes are given as ``(n_steps, n_joints)`` and so on. Sides are the strings
``"left"`` and ``"right"``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

SIDES: tuple[str, str] = ("left", "right")
"""The two arms, in the order every per-arm structure uses."""


@dataclass(frozen=True)
class JointLimits:
    """Limits of one arm's joints.

    Attributes:
        lower, upper: array, shape (n_joints,), rad.
        velocity: array, shape (n_joints,), rad/s (absolute).
        effort: array, shape (n_joints,), N·m (continuous torque).
    """

    lower: np.ndarray
    upper: np.ndarray
    velocity: np.ndarray
    effort: np.ndarray

    def clip(self, q: np.ndarray) -> np.ndarray:
        """Positions clipped into [lower, upper]; ``q`` has shape (..., n_joints)."""
        return np.clip(q, self.lower, self.upper)


@dataclass(frozen=True)
class JointState:
    """One reading of one arm.

    Attributes:
        t: time of the reading on the runtime's clock, s.
        position: array, shape (n_joints,), rad.
        velocity: array, shape (n_joints,), rad/s.
        effort: array, shape (n_joints,), N·m, or None where the hardware does not report it.
    """

    t: float
    position: np.ndarray
    velocity: np.ndarray
    effort: np.ndarray | None = None

    def __init__(
        self, t: float, position: np.ndarray, velocity: np.ndarray, effort: np.ndarray | None = None
    ) -> None:
        # Every control tick builds one per arm: filling __dict__ directly costs half the generated frozen
        # __init__ (which goes through object.__setattr__ per field). Still frozen: setattr raises.
        d = self.__dict__
        d["t"], d["position"], d["velocity"], d["effort"] = t, position, velocity, effort


@dataclass(frozen=True)
class JointCommand:
    """A position command for one arm (the servos run in position mode, as in the seed).

    Attributes:
        position: array, shape (n_joints,), rad.
        velocity: array, shape (n_joints,), rad/s feed-forward, or None.
    """

    position: np.ndarray
    velocity: np.ndarray | None = None

    def __init__(self, position: np.ndarray, velocity: np.ndarray | None = None) -> None:
        d = self.__dict__  # one per arm and control tick: see JointState.__init__
        d["position"], d["velocity"] = position, velocity


@dataclass(frozen=True)
class Trajectory:
    """Sampled joint trajectory of one arm.

    Attributes:
        t: array, shape (n_steps,), s, strictly increasing.
        q: array, shape (n_steps, n_joints), rad.
        joint_names: names of the columns of ``q``.
    """

    t: np.ndarray
    q: np.ndarray
    joint_names: tuple[str, ...]


@dataclass(frozen=True)
class WaypointPlan:
    """What the runtime executes: per-arm waypoints, synchronised per waypoint index.

    Both arms have the same number of waypoints; the runtime's barrier keeps either arm from starting
    waypoint k+1 before both have reached waypoint k.

    Attributes:
        t: array, shape (n_waypoints,), nominal time of each waypoint from the start of the throw, s.
        q: side -> array, shape (n_waypoints, n_joints), rad.
        qd: side -> array, shape (n_waypoints, n_joints), rad/s at each waypoint (for the cubic
            segments; zero at both ends).
        joint_names: side -> joint names of the columns.
    """

    t: np.ndarray
    q: dict[str, np.ndarray]
    qd: dict[str, np.ndarray]
    joint_names: dict[str, tuple[str, ...]]

    @property
    def n_waypoints(self) -> int:
        return int(self.t.shape[0])

    def start(self, side: str) -> np.ndarray:
        """Start pose of one arm, shape (n_joints,)."""
        return self.q[side][0]


@dataclass(frozen=True)
class BallObservation:
    """Where the ball was seen (or simulated) at one instant.

    Attributes:
        t: time, s.
        xyz: array, shape (3,), m, robot frame.
        pixel: (u, v) in the colour image, or None for simulator truth.
        radius: apparent radius in pixels, or None.
        confidence: 0..1 (1 for simulator truth).
    """

    t: float
    xyz: np.ndarray
    pixel: tuple[float, float] | None = None
    radius: float | None = None
    confidence: float = 1.0


@dataclass(frozen=True)
class BallTrail:
    """The ball's path during and after a throw.

    Attributes:
        t: array, shape (n,), s.
        xyz: array, shape (n, 3), m, robot frame (x toward the hoop, z up, origin on the floor below the
            midpoint between the shoulders).
        velocity: array, shape (n, 3), m/s, or None when only positions were observed (camera).
        release_time: when the ball left both grippers, s, or None if it never did.
        release_velocity: array, shape (3,), m/s at release, or None.
        landing_point: array, shape (3,), where the ball first touched the floor, or None.
    """

    t: np.ndarray
    xyz: np.ndarray
    velocity: np.ndarray | None = None
    release_time: float | None = None
    release_velocity: np.ndarray | None = None
    landing_point: np.ndarray | None = None


@dataclass(frozen=True)
class Fault:
    """Something that went wrong during a rollout. ``kind`` is a short machine-readable tag."""

    kind: str
    message: str
    t: float | None = None
    side: str | None = None


@dataclass(frozen=True)
class Perturbation:
    """One rollout's draw of what varies between real throws (``perturb:`` of an experiment).

    A backend applies what it models (``backend.perturb(p)`` before ``prepare``) and names the rest in its
    ``perturb_ignored(p)``; identity values (offset 0, factors 1, latency 0) mean "as configured".

    Attributes:
        ball_offset: array, shape (3,), m: the ball's place between the grippers moved by this (robot frame).
        servo_gain: factor on the servos' position gain.
        latency: extra command latency, s.
        contact_stiffness, contact_damping, friction: factors on the ball's contact parameters.
        camera_noise: std of extra noise on each camera-measured ball position, per axis, m.
        missed_ticks: probability that a control tick's command does not reach an arm's servos (per arm, per
            tick; a missed deadline on a loaded host), drawn from ``tick_seed``'s stream.
        tick_seed: seed of the per-tick draws of ``missed_ticks``.
    """

    ball_offset: np.ndarray = field(default_factory=lambda: np.zeros(3))
    servo_gain: float = 1.0
    latency: float = 0.0
    contact_stiffness: float = 1.0
    contact_damping: float = 1.0
    friction: float = 1.0
    camera_noise: float = 0.0
    missed_ticks: float = 0.0
    tick_seed: int = 0

    @property
    def is_identity(self) -> bool:
        return (
            not np.any(self.ball_offset)
            and self.servo_gain == 1.0
            and self.latency == 0.0
            and self.contact_stiffness == self.contact_damping == self.friction == 1.0
            and self.camera_noise == 0.0
        )


@dataclass
class RolloutResult:
    """Everything one rollout produced; what evaluators return and ``rollouts.jsonl`` records.

    Attributes:
        rollout_id: index of the rollout within the run.
        generation: optimiser generation it belongs to.
        x: array, shape (n_params,), the normalised parameter vector the optimiser asked for.
        cost: the value told to the optimiser (minimised; penalties for rejected plans included).
        reward_parts: named components of the reward (e.g. ``min_hoop_distance``, ``throw_distance``).
        success: True only if the task succeeded (the ball went down through the ring).
        valid: False if validation rejected the plan before anything moved (or the rollout failed).
        violation: the first validation failure, human-readable, when not valid.
        executed: True only when the plan ran as a throw; False for a rejected plan and a failed rollout.
        failure: why an attempted execution failed (e-stop, watchdog, fault, camera saw no flight, failed pick,
            worker crash), naming what failed; None for an executed throw and for a rejected plan (whose reason
            is ``violation``). A failed rollout is never told to the optimiser as a throw (docs/learning.md).
        perturbation: what the backend varied for this rollout (``perturb:``), or None.
        trail: the ball's trail, or None when nothing was thrown.
        joint_trajectories: side -> measured trajectory, when kept.
        timing: loop statistics (per arm p50/p99/max period, jitter, overruns, skew).
        faults: faults during execution.
        worker: which evaluator worker ran it.
        wall_time: seconds of wall time the rollout took.
    """

    rollout_id: int
    generation: int
    x: np.ndarray
    cost: float
    reward_parts: dict[str, float] = field(default_factory=dict)
    success: bool = False
    valid: bool = True
    violation: str | None = None
    trail: BallTrail | None = None
    joint_trajectories: dict[str, Trajectory] | None = None
    timing: dict[str, Any] = field(default_factory=dict)
    faults: list[Fault] = field(default_factory=list)
    worker: str = ""
    wall_time: float = 0.0
    executed: bool = True
    failure: str | None = None
    perturbation: Perturbation | None = None

    @property
    def failed(self) -> bool:
        """True for a failed rollout: the execution was attempted and did not give a throw."""
        return self.failure is not None
