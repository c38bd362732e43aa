"""Small, fast stand-ins for the policy, runtime, backend, reward and optimiser.

They exercise the runner, the evaluators and the run directory without PyBullet, e.g. to try an optimiser
plugin on a whole run in seconds: the "throw" lands where a quadratic of the parameters says, plus seeded
noise, so the same rollout seed gives the same cost on any worker. Register the plugins on your own manager
(they are named ``fake``: backend, reward, optimizer) and run with :data:`PARTS`:

>>> from hilrt.plugins import PluginManager
>>> import hilrt.testing.fakes as fakes
>>> pm = PluginManager(load_entry_points=False); pm.register(fakes)
>>> pm.names("backend")
['fake']
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from hilrt.learn.episode import Parts
from hilrt.plugins import PluginSpec, hookimpl
from hilrt.types import SIDES, BallTrail, Trajectory, WaypointPlan

DIM = 6
TARGET = np.linspace(-0.5, 0.5, DIM)


@dataclass
class FakePlanResult:
    plan: WaypointPlan | None
    trajectories: dict[str, Trajectory] | None
    violation: str | None


class FakePolicy:
    """A 6-parameter "policy": the plan's waypoints carry ``x`` itself; ``|x_i| > 3`` is rejected."""

    dim = DIM
    names = (
        "delay_elbow",
        "delay_wrist1",
        "pan",
        "lift_start",
        "lift_end",
        "elbow_end",
    )

    def __init__(self) -> None:
        self.x0 = np.zeros(DIM)
        self.lower = -np.full(DIM, 4.0)
        self.upper = np.full(DIM, 4.0)
        self.groups = {"left": list(range(DIM // 2)), "right": list(range(DIM // 2, DIM))}
        self.slices = {"delays": slice(0, 2), "pan": slice(2, 3), "angles": slice(3, 6)}

    @classmethod
    def from_config(cls, cfg: Any) -> FakePolicy:
        return cls()

    def decode(self, x: np.ndarray) -> dict[str, Any]:
        """Physical-looking parameters, laid out like a per-arm codec's (delays, pan, per-arm angles)."""
        v = 0.1 * np.asarray(x, dtype=float)
        arm = {"lift_start": v[3], "lift_end": v[4], "elbow_end": v[5]}
        return {
            "delay_elbow": v[0],
            "delay_wrist1": v[1],
            "pan": v[2],
            "left": {k: float(a) for k, a in arm.items()},
            "right": {k: float(-a) for k, a in arm.items()},
        }

    def plan(self, x: np.ndarray) -> FakePlanResult:
        x = np.asarray(x, dtype=float)
        t = np.linspace(0.0, 0.2, 5)
        q = np.outer(np.linspace(0.0, 1.0, 5), x)
        trajs = {s: Trajectory(t, q, tuple(f"{s}_joint{i + 1}" for i in range(DIM))) for s in SIDES}
        bad = np.flatnonzero(np.abs(x) > 3.0)
        if bad.size:
            return FakePlanResult(None, trajs, f"parameter {int(bad[0])} out of range: {x[bad[0]]:.2f}")
        plan = WaypointPlan(
            t=t,
            q={s: q for s in SIDES},
            qd={s: np.zeros_like(q) for s in SIDES},
            joint_names={s: tuple(f"{s}_joint{i + 1}" for i in range(DIM)) for s in SIDES},
        )
        return FakePlanResult(plan, trajs, None)

    def penalty(self, violation: Any) -> float:
        return 10.0


@dataclass
class FakeExecution:
    ok: bool
    trajectories: dict[str, Trajectory]
    timing: dict[str, Any]
    faults: list = field(default_factory=list)


class FakeRuntime:
    def __init__(self, arms: Any, clock: Any, config: Any, observers: Any = (), estop: Any = None) -> None:
        self.arms = arms

    async def execute(self, plan: WaypointPlan) -> FakeExecution:
        trajs = {s: Trajectory(plan.t, plan.q[s], plan.joint_names[s]) for s in SIDES}
        # Overruns that differ per rollout and per arm (how many final joint targets are > 0 on the left,
        # beyond ±0.5 on the right), so a test of their totals cannot pass on a constant.
        end = {s: np.asarray(plan.q[s][-1]) for s in SIDES}
        overruns = {"left": int(np.sum(end["left"] > 0)), "right": int(np.sum(np.abs(end["right"]) > 0.5))}
        timing = {
            "arms": {s: {"period": {"p50": 0.004, "p99": 0.004}, "overruns": overruns[s]} for s in SIDES}
        }
        return FakeExecution(True, trajs, timing)


def fake_runtime(arms: Any, clock: Any, config: Any, observers: Any = (), estop: Any = None) -> FakeRuntime:
    return FakeRuntime(arms, clock, config, observers, estop)


class FakeBackendOptions(BaseModel):
    model_config = ConfigDict(extra="forbid")

    noise: float = 0.01
    sleep_s: float = 0.0  # wall time per rollout, to look like work
    fail_probability: float = (
        0.0  # a rollout fails (rollout_failure) with this probability, drawn from its seed
    )
    fail_kind: str = "fake_no_flight"  # the fault kind of such a failure


class _Clock:
    def __init__(self) -> None:
        self.t = 0.0

    def now(self) -> float:
        return self.t

    async def sleep_until(self, t: float) -> None:
        self.t = max(self.t, t)


class FakeBackend:
    """Lands the ball at ``x`` (the plan's last waypoint) plus seeded noise."""

    name = "fake"
    realtime = False

    def __init__(self, options: FakeBackendOptions, experiment: Any = None, seed: int = 0) -> None:
        self.options = options
        self.clock = _Clock()
        self.arms: dict[str, Any] = {}
        self._rng = np.random.default_rng(seed)
        self._plan: WaypointPlan | None = None

    def reseed(self, seed: int) -> None:
        self._rng = np.random.default_rng(seed)
        self._fails = bool(np.random.default_rng([seed, 99]).uniform() < self.options.fail_probability)

    _fails = False
    perturbations: list[Any] = []  # noqa: RUF012 - what perturb() was given, per instance after the first call

    def perturb(self, p: Any) -> None:
        """Record the perturbation; a perturbed fake lands off by the ball offset (x, y, z → first 3 params)."""
        self.perturbations = [*self.perturbations, p]
        self._offset = np.zeros(3) if p is None else np.asarray(p.ball_offset, dtype=float)

    def perturb_ignored(self, cfg: Any) -> list[str]:
        keys = ("servo_gain", "latency", "contact", "camera_noise", "missed_ticks")
        return [k for k in keys if getattr(cfg, k) > 0]

    _offset = np.zeros(3)

    def rollout_failure(self) -> Any:
        from hilrt.types import Fault

        return Fault(self.options.fail_kind, "the fake camera saw no flight") if self._fails else None

    async def prepare(self, plan: WaypointPlan) -> None:
        if self.options.sleep_s:
            time.sleep(self.options.sleep_s)
        self._plan = plan

    async def finish(self) -> BallTrail:
        assert self._plan is not None
        x = self._plan.q["left"][-1]
        end = x + self.options.noise * self._rng.standard_normal(x.shape)
        end[:3] += self._offset
        t = np.linspace(0.0, 1.0, 3)
        xyz = np.stack([np.zeros(3), np.ones(3), np.ones(3) * 2])
        # The fake "landing point" is the whole noisy parameter vector, not a point in space.
        return BallTrail(
            t=t, xyz=xyz, release_time=0.1, release_velocity=np.array([3.0, 0.0, 4.0]), landing_point=end
        )

    def close(self) -> None:
        pass


@dataclass
class FakeRewardValue:
    cost: float
    parts: dict[str, float]
    success: bool


def fake_reward(options: Any = None, experiment: Any = None) -> Any:
    def reward(trail: BallTrail, task: Any) -> FakeRewardValue:
        end = np.asarray(trail.landing_point)
        d = float(np.sum((end - TARGET) ** 2))
        return FakeRewardValue(d, {"distance2": d}, d < 0.05)

    return reward


class FakeOptimizerOptions(BaseModel):
    model_config = ConfigDict(extra="forbid")

    popsize: int = Field(6, ge=2)
    sigma0: float = Field(0.5, gt=0.0)


class FakeOptimizer:
    """A seeded (μ/μ, λ) evolution strategy with a shrinking step; state includes the RNG."""

    def __init__(
        self,
        options: FakeOptimizerOptions,
        *,
        x0: np.ndarray,
        lower: np.ndarray,
        upper: np.ndarray,
        groups: Any = None,
        seed: int = 0,
    ) -> None:
        self.popsize = options.popsize
        self.mean = np.asarray(x0, dtype=float).copy()
        self.sigma = options.sigma0
        self.lower, self.upper = np.asarray(lower), np.asarray(upper)
        self.rng = np.random.default_rng(seed)
        self._best: tuple[np.ndarray, float] = (self.mean.copy(), float("inf"))

    def ask(self) -> np.ndarray:
        return self._draw(self.popsize)

    def redraw(self, i: int) -> np.ndarray:
        return self._draw(1)[0]

    def _draw(self, n: int) -> np.ndarray:
        z = self.rng.standard_normal((n, self.mean.size))
        return np.clip(self.mean + self.sigma * z, self.lower, self.upper)

    def on_learned(self) -> None:
        self.learned_calls = getattr(self, "learned_calls", 0) + 1

    def tell(self, x: np.ndarray, costs: np.ndarray) -> None:
        order = np.argsort(costs)
        self.mean = x[order[: max(1, self.popsize // 2)]].mean(axis=0)
        self.sigma *= 0.9
        if costs[order[0]] < self._best[1]:
            self._best = (x[order[0]].copy(), float(costs[order[0]]))

    @property
    def best(self) -> tuple[np.ndarray, float]:
        return self._best

    def state_dict(self) -> dict[str, Any]:
        return {
            "mean": self.mean.copy(),
            "sigma": self.sigma,
            "rng": self.rng.bit_generator.state,
            "best": self._best,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.mean = np.asarray(state["mean"]).copy()
        self.sigma = float(state["sigma"])
        self.rng.bit_generator.state = state["rng"]
        self._best = state["best"]

    def diagnostics(self) -> dict[str, Any]:
        return {"sigma": self.sigma}


PARTS = Parts(policy=FakePolicy.from_config, runtime=fake_runtime)
"""The fake policy and runtime, for ``Runner``/evaluators/``hilrt.cli.main(..., parts=PARTS)``."""


@hookimpl
def hilrt_backends() -> list[PluginSpec]:
    return [
        PluginSpec("backend", "fake", FakeBackend, FakeBackendOptions, "fast fake backend (hilrt.testing)")
    ]


@hookimpl
def hilrt_rewards() -> list[PluginSpec]:
    return [PluginSpec("reward", "fake", fake_reward, description="fake reward (hilrt.testing)")]


@hookimpl
def hilrt_optimizers() -> list[PluginSpec]:
    return [PluginSpec("optimizer", "fake", FakeOptimizer, FakeOptimizerOptions, "fake ES (hilrt.testing)")]
