"""A 3-D view of a run in rerun (https://rerun.io): the robot from its URDF with animated joints, planned and
executed waypoints (the flanges' paths), the ball's trail, the hoop, and the fitness per generation.

Entity paths (what a blueprint or a reader of the ``.rrd`` refers to):

- ``robot/…``: the URDF (geometry and static transforms, logged once); ``robot/joints/<joint>``: one
  ``Transform3D`` per joint and joint state (timeline ``time``, the runtime's seconds);
- ``world/hoop``: the hoop's rim (static); ``world/ball``: the latest ball position and ``world/ball/trail``
  the trail so far (timeline ``time``); ``world/landing``: landing points of the rollouts (timeline
  ``rollout``);
- ``world/waypoints/planned/<side>`` and ``world/waypoints/executed/<side>``: flange paths, LineStrips3D
  (timeline ``rollout``);
- ``fitness/best`` and ``fitness/mean``: Scalars (timeline ``generation``).

:class:`RerunView` only logs; :func:`watch_bus` feeds it from bus messages (``hilrt monitor --rerun``) and
:func:`log_run_dir` from a run directory (``hilrt report --rerun``).
"""

from __future__ import annotations

import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from hilrt.config.schema import RobotConfig
from hilrt.motion import kinematics, robot_model
from hilrt.motion.urdf import urdf_from_config
from hilrt.types import SIDES

APPLICATION_ID = "hilrt"


class RerunView:
    """Logs hilrt's data to one rerun recording stream (a file, a spawned viewer or a gRPC viewer)."""

    def __init__(self, rec: Any, robot: RobotConfig | None = None) -> None:
        self.rec = rec
        self.robot_cfg = robot or RobotConfig()
        self._trail: list[np.ndarray] = []
        self._joints: dict[str, Any] = {}
        self._executed: dict[str, list[np.ndarray]] = {s: [] for s in SIDES}

    @classmethod
    def to_file(cls, path: Path, robot: RobotConfig | None = None, name: str = "hilrt") -> RerunView:
        """A view written to an ``.rrd`` file."""
        import rerun as rr

        rec = rr.RecordingStream(APPLICATION_ID, recording_id=name)
        rec.save(str(path))
        return cls(rec, robot)

    @classmethod
    def viewer(cls, robot: RobotConfig | None = None, connect: str | None = None) -> RerunView:
        """A view streamed live: to the viewer at ``connect`` (a ``rerun+http://…/proxy`` URL), else a spawned one."""
        import rerun as rr

        rec = rr.RecordingStream(APPLICATION_ID)
        if connect:
            rec.connect_grpc(connect)
        else:
            rec.spawn()
        return cls(rec, robot)

    def __enter__(self) -> RerunView:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        self.rec.flush()
        self.rec.disconnect()

    # -- the scene -----------------------------------------------------------------------------------------

    def log_robot(self) -> None:
        """The robot's URDF (written from the robot config), static; joints then animate it."""
        from rerun.urdf import UrdfTree

        with tempfile.TemporaryDirectory() as d:
            path = Path(d) / "robot.urdf"
            path.write_text(urdf_from_config(self.robot_cfg))
            tree = UrdfTree.from_file_path(path, entity_path_prefix="robot")
            tree.log_to_recording(self.rec)
        self._joints = {j.name: j for j in tree.joints() if j.joint_type != "fixed"}

    def log_hoop(self, center: Any, radius: float, n: int = 64) -> None:
        """The hoop's rim, horizontal, static. ``center`` shape (3,), m."""
        import rerun as rr

        a = np.linspace(0.0, 2 * np.pi, n + 1)
        c = np.asarray(center, dtype=float)
        rim = np.stack([c[0] + radius * np.cos(a), c[1] + radius * np.sin(a), np.full_like(a, c[2])], axis=1)
        self.rec.log("world/hoop", rr.LineStrips3D([rim], colors=[(255, 120, 0)]), static=True)

    # -- streams -------------------------------------------------------------------------------------------

    def joint_state(self, side: str, t: float, position: Any) -> None:
        """One arm's joint angles (shape (6,), rad) at runtime time ``t`` (s); also extends its executed path."""
        import rerun as rr

        q = np.asarray(position, dtype=float)
        self.rec.set_time("time", duration=float(t))
        for spec, value in zip(robot_model.JOINT_SPECS, q, strict=False):
            joint = self._joints.get(f"{side}_{spec.name}")
            if joint is not None:
                self.rec.log(f"robot/joints/{joint.name}", joint.compute_transform(float(value)))
        self._executed.setdefault(side, []).append(q)
        self.rec.log(f"joints/{side}", rr.Scalars(q))

    def ball(self, t: float, xyz: Any) -> None:
        """A ball observation (shape (3,), m) at time ``t``: the ball and its trail so far."""
        import rerun as rr

        p = np.asarray(xyz, dtype=float)
        self._trail.append(p)
        self.rec.set_time("time", duration=float(t))
        self.rec.log("world/ball", rr.Points3D([p], radii=[0.12], colors=[(230, 90, 20)]))
        self.rec.log("world/ball/trail", rr.LineStrips3D([np.array(self._trail)], colors=[(230, 90, 20)]))

    def waypoints(self, which: str, side: str, q: Any, rollout: int | None = None) -> None:
        """A path of joint waypoints (shape (k, 6), rad) drawn as the flange's path; ``which`` is
        ``planned`` or ``executed``."""
        import rerun as rr

        q = np.atleast_2d(np.asarray(q, dtype=float))
        if rollout is not None:
            self.rec.set_time("rollout", sequence=int(rollout))
        path = kinematics.flange_positions(q, side, self.robot_cfg)
        color = (40, 160, 255) if which == "planned" else (40, 220, 90)
        self.rec.log(f"world/waypoints/{which}/{side}", rr.LineStrips3D([path], colors=[color]))

    def end_rollout(self, rollout: int, landing_point: Any = None) -> None:
        """A rollout ended: draw the executed paths collected from its joint states; start a new trail."""
        import rerun as rr

        for side, qs in self._executed.items():
            if len(qs) > 1:
                self.waypoints("executed", side, np.array(qs), rollout)
        self._executed = {s: [] for s in SIDES}
        self._trail = []
        if landing_point is not None and len(landing_point) == 3:
            self.rec.set_time("rollout", sequence=int(rollout))
            self.rec.log("world/landing", rr.Points3D([np.asarray(landing_point, dtype=float)], radii=[0.03]))

    def fitness(self, generation: int, best: float, mean: float | None = None) -> None:
        """The generation's best (and mean) cost."""
        import rerun as rr

        self.rec.set_time("generation", sequence=int(generation))
        self.rec.log("fitness/best", rr.Scalars([float(best)]))
        if mean is not None:
            self.rec.log("fitness/mean", rr.Scalars([float(mean)]))


def feed(view: RerunView, msg: Mapping[str, Any]) -> None:
    """Log one bus message (docs/bus.md) that the view shows; others are ignored."""
    kind = msg.get("kind")
    if kind == "joint_state":
        view.joint_state(msg["side"], msg["t"], msg["position"])
    elif kind == "ball":
        view.ball(msg["t"], msg["xyz"])
    elif kind == "rollout":
        view.end_rollout(int(msg["rollout_id"]), msg.get("landing_point"))
    elif kind == "generation":
        mean = msg.get("cost_mean", (msg.get("record") or {}).get("cost_mean"))
        view.fitness(int(msg["generation"]), float(msg["generation_best_cost"]), mean)


def log_run_dir(view: RerunView, run_dir: Path, policy: Any = None) -> dict[str, int]:
    """A run directory's figures: hoop, fitness per generation, landing points, and (with ``policy``) the
    planned waypoints of every rollout and the robot moving through the best one's. Returns counts."""
    from hilrt.config import load_config
    from hilrt.learn.rundir import RunDir

    cfg = load_config(run_dir / "config.yaml")
    rd = RunDir.open(run_dir)
    view.log_robot()
    if cfg.task.kind == "hoop":
        view.log_hoop(cfg.task.hoop.center, cfg.task.hoop.radius)
    gens = list(rd.generations())
    for g in gens:
        view.fitness(int(g["generation"]), float(g["cost_best"]), g.get("cost_mean"))
    rollouts = sorted(rd.rollouts(), key=lambda r: r["rollout_id"])
    planned = 0
    best = min(rollouts, key=lambda r: r["cost"], default=None)
    for r in rollouts:
        view.end_rollout(int(r["rollout_id"]), r.get("landing_point"))
        if policy is not None and r.get("x") is not None:
            res = policy.plan(np.asarray(r["x"], dtype=float))
            if res.plan is not None:
                for side in SIDES:
                    view.waypoints("planned", side, res.plan.q[side], int(r["rollout_id"]))
                planned += 1
    if policy is not None and best is not None and best.get("x") is not None:
        res = policy.plan(np.asarray(best["x"], dtype=float))
        if res.plan is not None:
            for k, t in enumerate(res.plan.t):
                for side in SIDES:
                    view.joint_state(side, float(t), res.plan.q[side][k])
    return {"generations": len(gens), "rollouts": len(rollouts), "planned": planned}


def watch_bus(view: RerunView, bus: Any, duration: float | None = None, stop: Any = None) -> int:
    """Stream the bus into ``view`` until ``duration`` s pass, ``stop`` (an Event) is set or Ctrl-C; returns
    the messages logged. The robot and, once a run's config is seen, its hoop are logged first."""
    import queue
    import time

    from hilrt.bus import keys

    inbox: queue.Queue[dict[str, Any]] = queue.Queue()
    # Zenoh threads only enqueue: the view's state is touched by this thread alone.
    bus.subscribe(f"{keys.ROOT}/**", lambda k, m: inbox.put(m))
    view.log_robot()
    configs: set[str] = set()
    n = 0
    end = None if duration is None else time.monotonic() + duration
    while (end is None or time.monotonic() < end) and not (stop is not None and stop.is_set()):
        try:
            msg = inbox.get(timeout=0.1)
        except queue.Empty:
            continue
        run_id = msg.get("run_id")
        if run_id and run_id not in configs:
            configs.add(run_id)
            for _key, cfg in bus.get(keys.run_key(run_id, "config"), timeout=1.0):
                hoop = ((cfg.get("config") or {}).get("task") or {}).get("hoop")
                if hoop:
                    view.log_hoop(hoop["center"], float(hoop["radius"]))
        feed(view, msg)
        n += 1
    return n
