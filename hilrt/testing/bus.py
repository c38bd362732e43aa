"""Bus configurations for tests that open Zenoh sessions (free loopback ports, never the default 7447), and a
published stand-in for a run."""

from __future__ import annotations

import socket
from pathlib import Path

from hilrt.config.schema import BusConfig


def free_port() -> int:
    """A TCP port on 127.0.0.1 that was free a moment ago."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def loopback_bus_config(certs: Path | None = None, **kw: object) -> BusConfig:
    """A BusConfig on free loopback ports (plain TCP and, with ``certs``, mutual TLS)."""
    return BusConfig(
        listen=[f"tcp/127.0.0.1:{free_port()}"],
        tls_listen=[f"tls/127.0.0.1:{free_port()}"],
        certs=certs,
        **{"connect_timeout": 2.0, **kw},
    )


class FakeRun:
    """A publisher-driven stand-in for ``hilrt run``: a hub session publishing a run and two arm loops.

    ``step()`` publishes one generation of ``popsize`` rollouts, joint states and loop statistics; used by
    tests and to try the monitor without a simulator.
    """

    def __init__(
        self, cfg: BusConfig, robot: str = "basketbot", run_id: str = "fake-run", popsize: int = 4
    ) -> None:
        import numpy as np

        from hilrt.bus.run_publisher import RunPublisher
        from hilrt.bus.session import BusSession
        from hilrt.bus.telemetry import BusObserver

        self.np = np
        self.bus = BusSession.open(cfg, role="runner")
        self.run = RunPublisher(self.bus, robot, run_id, generations=10)
        self.run.set_config(
            {
                "name": "fake",
                "robot": {"name": robot},
                "task": {"hoop": {"center": [1.5, 0.0, 1.7], "radius": 0.25}},
            }
        )
        self.run.on_command(self.run.control.handle)
        self.observer = BusObserver(self.bus, robot, decimation=1)
        self.popsize = popsize
        self.gen = 0
        self.rollouts = 0
        self.rng = np.random.default_rng(0)
        self.run.status("running")

    def step(self) -> None:
        costs = []
        for _ in range(self.popsize):
            cost = float(1.0 / (1 + self.gen) + 0.1 * self.rng.random())
            costs.append(cost)
            x = self.rng.normal(size=54)
            self.run.rollout(
                {"rollout_id": self.rollouts, "generation": self.gen, "cost": cost, "x": x.tolist(),
                 "success": cost < 0.3, "valid": True}
            )  # fmt: skip
            self.rollouts += 1
        self.telemetry()
        self.run.generation(self.gen, costs, best_cost=min(costs))
        self.gen += 1
        self.run.status()

    def telemetry(self) -> None:
        """Ten joint states per arm, one loop-statistics message and one ball observation."""
        from hilrt.types import BallObservation, JointState

        np = self.np
        for i in range(10):
            for side in ("left", "right"):
                q = np.full(6, 0.01 * i)
                self.observer.on_joint_state(side, JointState(t=i * 0.004, position=q, velocity=np.zeros(6)))
        arm = {"ticks": 250, "period": {"p50": 0.004, "p99": 0.0042, "max": 0.005}, "jitter": {"std": 2e-5},
               "lateness": {"p99": 1e-4}, "overruns": 0}  # fmt: skip
        self.observer.on_stats(
            {"t": 1.0, "clock": "virtual", "rate_hz": 250.0, "arms": {"left": arm, "right": arm}}
        )
        self.observer.on_ball(BallObservation(t=0.5, xyz=np.array([1.2, 0.0, 1.7])))

    def close(self) -> None:
        self.run.status("finished")
        self.observer.close()
        self.run.close()
        self.bus.close()
