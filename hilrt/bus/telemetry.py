"""What a robot publishes: joint states, loop statistics, faults and ball observations (:class:`BusObserver`, a
runtime observer) and a camera's ball observations (:class:`BallPublisher`).

Their ``put`` calls run on the caller's thread with ``CongestionControl.DROP`` (microseconds, never blocking), so
they are safe to call from a control task on the asyncio loop.
"""

from __future__ import annotations

import logging
from collections.abc import Iterable
from typing import Any

import numpy as np

from hilrt.bus import codec, keys
from hilrt.bus.estop_relay import EstopRelay
from hilrt.bus.session import BusSession
from hilrt.runtime.estop import EStop
from hilrt.types import SIDES, BallObservation, BallTrail, Fault, JointState

log = logging.getLogger(__name__)


class BusObserver:
    """A runtime observer (``hilrt.runtime.Runtime(..., observers=[obs])``) publishing to the bus.

    Publishes every ``decimation``-th joint state per arm on ``hilrt/<robot>/arm/<side>/state`` (use 1 on
    hardware, ``bus.joint_state_decimation`` in faster-than-real-time simulation), loop statistics on
    ``hilrt/<robot>/loop/stats``, faults on ``hilrt/<robot>/fault`` and ball observations on
    ``hilrt/<robot>/vision/ball``; holds a liveliness token per arm loop (``arm_left``, ``arm_right``) while
    open. ``on_*`` methods never raise into the control task: a failed put is counted in ``errors``.
    An authenticated ``estop`` command triggers :attr:`estop` (its relay's latch: build the observed runtime
    with ``estop=obs.estop``); :meth:`on_trail` publishes the simulator's ball after a rollout.
    """

    def __init__(
        self,
        bus: BusSession,
        robot: str,
        *,
        decimation: int = 1,
        sides: Iterable[str] = SIDES,
        tokens: bool = True,
        express: bool = False,
        relay: EstopRelay | None = None,
    ) -> None:
        if decimation < 1:
            raise ValueError("decimation must be >= 1")
        self.bus = bus
        self.robot = keys.check_robot(robot)
        self.decimation = int(decimation)
        self._pubs = {
            s: bus.publisher(keys.arm_state(robot, s), "joint_state", express=express) for s in sides
        }
        self._ticks = dict.fromkeys(self._pubs, 0)
        self._seq = dict.fromkeys(self._pubs, 0)
        self._tokens = [bus.token(robot, f"arm_{s}") for s in self._pubs] if tokens else []
        self.published = 0
        self.errors = 0
        # Listen for e-stops from the start (no window before the first rollout); a latched e-stop is also
        # reported as a fault of the robot at once, whether or not a runtime was moving.
        self.relay = relay if relay is not None else EstopRelay(bus, robot)
        if self.relay.on_estop is None:
            self.relay.on_estop = self._estop_fault
        self.relay.listen()

    def _estop_fault(self, reason: str) -> None:
        self.on_fault(Fault("estop", reason))

    @property
    def estop(self) -> EStop:
        """The latch an accepted bus ``estop`` triggers: pass it to the runtime (``Runtime(..., estop=...)``)."""
        return self.relay.estop

    @classmethod
    def for_config(cls, bus: BusSession, cfg: Any, *, realtime: bool, **kw: Any) -> BusObserver:
        """From an ExperimentConfig: full rate on the wall clock, decimated in simulation."""
        dec = 1 if realtime else int(cfg.bus.joint_state_decimation)
        return cls(bus, cfg.robot.name, decimation=dec, **kw)

    def on_joint_state(self, side: str, state: JointState) -> None:
        n = self._ticks.get(side)
        if n is None:
            return
        self._ticks[side] = n + 1
        if n % self.decimation:
            return
        seq = self._seq[side]
        self._seq[side] = seq + 1
        try:
            self._pubs[side].put(codec.joint_state(self.robot, side, state, seq))
            self.published += 1
        except Exception:
            self.errors += 1

    def _put(self, key: str, msg: dict[str, Any]) -> None:
        try:
            self.bus.put(key, msg)
            self.published += 1
        except Exception:
            self.errors += 1

    def on_stats(self, stats: dict[str, Any]) -> None:
        self._put(keys.loop_stats(self.robot), codec.loop_stats(self.robot, stats))

    def on_fault(self, fault: Fault) -> None:
        self._put(keys.fault(self.robot), codec.fault(self.robot, fault))

    def on_ball(self, obs: BallObservation, source: str = "sim", rollout_id: int | None = None) -> None:
        self._put(keys.ball(self.robot), codec.ball(self.robot, obs, source=source, rollout_id=rollout_id))

    def on_trail(self, trail: BallTrail | None, rollout_id: int | None = None, max_samples: int = 50) -> None:
        """The simulator's ball during one rollout, as up to ``max_samples`` evenly spaced ball messages."""
        if trail is None or len(trail.t) == 0:
            return
        idx = np.unique(np.linspace(0, len(trail.t) - 1, min(max_samples, len(trail.t))).astype(int))
        for i in idx:
            obs = BallObservation(t=float(trail.t[i]), xyz=np.asarray(trail.xyz[i], dtype=float))
            self.on_ball(obs, source="sim", rollout_id=rollout_id)

    def close(self) -> None:
        for p in self._pubs.values():
            self.bus.forget(p.zenoh)
        for t in self._tokens:
            self.bus.forget(t)
        self._pubs.clear()
        self._tokens.clear()
        self.relay.close()


class BallPublisher:
    """A camera/tracker component: ball observations plus the ``camera`` liveliness token."""

    def __init__(self, bus: BusSession, robot: str, *, source: str = "camera") -> None:
        self.bus = bus
        self.robot = keys.check_robot(robot)
        self.source = source
        self._key = keys.ball(robot)
        self._token = bus.token(robot, "camera")

    def publish(self, obs: BallObservation, rollout_id: int | None = None) -> None:
        self.bus.put(self._key, codec.ball(self.robot, obs, source=self.source, rollout_id=rollout_id))

    def close(self) -> None:
        self.bus.forget(self._token)
