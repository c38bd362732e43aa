"""The ``mujoco`` backend: the same robot, cradle, soft ball and hoop as ``pybullet``, in MuJoCo.

One episode, exactly as with ``pybullet`` (docs/simulation.md)::

    await backend.prepare(plan)      # arms reset to the start pose, ball spawned between the grippers, settled
    await Runtime(backend.arms, backend.clock, cfg.runtime).execute(plan)   # physics steps in on_advance
    trail = await backend.finish()   # arms hold; the ball flies until it lands, rests or leaves the scene

The servos are the shared :class:`~hilrt.runtime.sim_arm.SimArm` and :func:`~hilrt.runtime.sim_arm.servo_velocity`
(velocity ``clip(ff + kp·error, ±π rad/s)``, sent to MuJoCo's velocity actuators once per control tick), the
trail the shared :class:`~hilrt.runtime.ball_trail.TrailRecorder`, the models :mod:`hilrt_mujoco.model`.
Once the released ball is clear of the resting robot it flies in a model without the robot (``flight_world``).
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from hilrt.config import ConfigError, ExperimentConfig
from hilrt.motion import kinematics
from hilrt.motion import robot_model as rm
from hilrt.runtime.ball_trail import TrailRecorder
from hilrt.runtime.sim_arm import SimArm, servo_velocity
from hilrt.runtime.virtual_clock import VirtualClock
from hilrt.types import SIDES, BallTrail, WaypointPlan
from hilrt_mujoco.bare import BareReplay
from hilrt_mujoco.model import build_flight_model, build_model
from hilrt_mujoco.options import MuJoCoOptions

SLACK = 0.05
"""m: more than the ball moves in a physics step (25 m/s at 2 ms), for :meth:`Scene.touching`."""
FLIGHT_HORIZON = 0.3
"""In flight, robot geoms nearer than this (bounding sphere) get their exact distance to the ball, m."""


def _ratio(a: float, b: float, what: str) -> int:
    n = round(a / b)
    if n < 1 or abs(n * b - a) > 1e-6 * a:
        raise ConfigError(f"backend: {what} ({a:g} / {b:g}) must be a whole number")
    return int(n)


def _as_slice(idx: np.ndarray) -> slice | np.ndarray:
    """``idx`` as a slice when it is a contiguous ascending range (cheaper indexing), else itself."""
    if len(idx) and np.array_equal(idx, np.arange(idx[0], idx[0] + len(idx))):
        return slice(int(idx[0]), int(idx[0]) + len(idx))
    return idx


class Scene:
    """The compiled model, its data and the addresses the backend reads and writes."""

    def __init__(self, experiment: ExperimentConfig, options: MuJoCoOptions) -> None:
        self.model = m = build_model(experiment, options)
        self.data = mujoco.MjData(m)
        names = [f"{s}_{j}" for s in SIDES for j in rm.JOINTS]
        self.qadr = np.array([m.joint(n).qposadr[0] for n in names])
        self.dadr = np.array([m.joint(n).dofadr[0] for n in names])
        self.act = np.array([m.actuator(n).id for n in names])
        ball = m.joint(m.body("ball").jntadr[0])
        self.ball_q = int(ball.qposadr[0])
        self.ball_v = int(ball.dofadr[0])
        self.ball_qsl = slice(self.ball_q, self.ball_q + 7)
        self.ball_vsl = slice(self.ball_v, self.ball_v + 6)
        self.ball_geom = m.geom("ball").id
        ball_body = m.body("ball").id
        self.robot_geom = (m.geom_bodyid > 0) & (m.geom_bodyid != ball_body)
        """Per geom: part of the robot."""
        self.robot_ids = np.flatnonzero(self.robot_geom)
        # Where the ball's centre must be to touch the floor or a hoop geom (static: from qpos0), with SLACK for
        # the step between the contacts' positions and the sampled one.
        mujoco.mj_forward(m, self.data)
        scene = np.flatnonzero((m.geom_bodyid == 0) & (m.geom_type != mujoco.mjtGeom.mjGEOM_PLANE))
        reach = m.geom_rbound[scene] + m.geom_margin[scene] + m.geom_rbound[self.ball_geom] + SLACK
        at = self.data.geom_xpos[scene]
        self._scene_box = ((at - reach[:, None]).min(0).tolist(), (at + reach[:, None]).max(0).tolist())
        floors = (m.geom_bodyid == 0) & (m.geom_type == mujoco.mjtGeom.mjGEOM_PLANE)
        self._floor_clear = float(m.geom_rbound[self.ball_geom] + m.geom_margin[floors].max() + SLACK)
        self.effort = np.concatenate([rm.EFFORT, rm.EFFORT])
        # Contiguous addresses (MuJoCo lays the arms' joints and actuators out in order): plain slices.
        self.qsl = _as_slice(self.qadr)
        self.dsl = _as_slice(self.dadr)
        self.asl = _as_slice(self.act)
        d = self.data
        self.arm_views: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None = None
        """Views on the arms' part of qpos, qvel, actuator_force and ctrl (the data's buffers live as long
        as it does), when the addresses are slices: every tick reads three and writes one."""
        if all(isinstance(x, slice) for x in (self.qsl, self.dsl, self.asl)):
            self.arm_views = (
                d.qpos[self.qsl],
                d.qvel[self.dsl],
                d.actuator_force[self.asl],
                d.ctrl[self.asl],
            )
        self.ball_views = (d.qpos[self.ball_q : self.ball_q + 3], d.qvel[self.ball_v : self.ball_v + 3])
        """Views on the ball's position and linear velocity, read at every trail sample (each access to a data
        field builds a new array: ≈ 1 µs)."""

    def reset(self, q: np.ndarray, ball_xyz: np.ndarray, ball_vel: np.ndarray | None = None) -> None:
        """Arms at ``q`` (12,) at rest, the ball at ``ball_xyz`` with ``ball_vel``; nothing kept from before."""
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        d.qpos[self.qadr] = q
        d.qpos[self.ball_q : self.ball_q + 3] = ball_xyz
        d.qpos[self.ball_q + 3 : self.ball_q + 7] = (1.0, 0.0, 0.0, 0.0)
        if ball_vel is not None:
            d.qvel[self.ball_v : self.ball_v + 3] = ball_vel
        d.ctrl[:] = 0.0
        mujoco.mj_forward(m, d)

    def touching(self, at: list[float]) -> bool:
        """Whether the ball (centre ``at``, its present position) touches the robot now."""
        d = self.data
        if d.ncon == 0:
            return False
        # The robot, the floor and the hoop touch only the ball (collision bits): away from the floor and the
        # hoop every contact is with the robot.
        x, y, z = at
        (x0, y0, z0), (x1, y1, z1) = self._scene_box
        if z > self._floor_clear and not (x0 < x < x1 and y0 < y < y1 and z0 < z < z1):
            return True
        g = d.contact.geom[: d.ncon]
        return bool(self.robot_geom[g].any())

    def robot_spheres(self) -> tuple[np.ndarray, np.ndarray]:
        """Bounding spheres of the robot's geoms now: centres (n, 3), radii (n,) (margins included)."""
        m, d = self.model, self.data
        ids = self.robot_ids
        return d.geom_xpos[ids].copy(), m.geom_rbound[ids] + m.geom_margin[ids]


class FlightScene:
    """The scene without the robot (:func:`~hilrt_mujoco.model.build_flight_model`): the ball's qpos (7,)
    and qvel (6,) come first."""

    def __init__(self, experiment: ExperimentConfig, options: MuJoCoOptions) -> None:
        self.model = build_flight_model(experiment, options)
        self.data = mujoco.MjData(self.model)
        # Views on the ball's position and linear velocity: every flight tick samples them, and each access
        # to a data field builds a new array.
        self.ball_views = (self.data.qpos[0:3], self.data.qvel[0:3])

    def take(self, scene: Scene) -> None:
        """The ball as it is in ``scene`` now (position, orientation, velocities)."""
        d, s = self.data, scene.data
        mujoco.mj_resetData(self.model, d)
        d.qpos[:] = s.qpos[scene.ball_qsl]
        d.qvel[:] = s.qvel[scene.ball_vsl]

    def give(self, scene: Scene) -> None:
        """The ball back into ``scene``, as it is here now."""
        d, s = self.data, scene.data
        s.qpos[scene.ball_qsl] = d.qpos
        s.qvel[scene.ball_vsl] = d.qvel
        mujoco.mj_forward(scene.model, s)


class MuJoCoBackend:
    """The simulated dual-arm robot, ball and hoop in MuJoCo (see the module docstring).

    Args:
        options: :class:`~hilrt_mujoco.options.MuJoCoOptions`.
        experiment: the experiment (robot mounting, task: hoop and ball, runtime rate).
        seed: seeds the spawn noise; :meth:`reseed` sets it per rollout.
    """

    name = "mujoco"
    realtime = False

    def __init__(self, options: MuJoCoOptions, experiment: ExperimentConfig, seed: int = 0) -> None:
        self.options = options
        self.experiment = experiment
        self.hz = float(options.physics_hz)
        self.substeps = _ratio(self.hz, experiment.runtime.rate_hz, "physics_hz / runtime.rate_hz")
        self.trail_every = _ratio(self.hz, options.trail_hz, "physics_hz / trail_hz")
        self.scene = Scene(experiment, options)
        self.flight = FlightScene(experiment, options) if options.flight_world else None
        self._flying = False
        self._robot_spheres: tuple[np.ndarray, np.ndarray] | None = None
        self._next_check = 0
        """The step from which the next hand-over check may run (a check that fails tells how far off it is)."""
        self._clear = 0.0
        """While flying: how far the ball may still travel before it can be within reach of the robot, m."""
        self._ball_r = float(experiment.task.ball.radius)
        self.q = np.zeros(12)
        self.qd = np.zeros(12)
        self.tau = np.zeros(12)
        self.target = np.zeros(12)
        self.ff = np.zeros(12)
        self.torque = np.ones(12, dtype=bool)
        self.v_max = np.concatenate([rm.VELOCITY, rm.VELOCITY])
        self._v_min = -self.v_max  # the servo law's lower clip, once (not a negation per tick)
        self._v = np.empty(12)  # the servo law's output buffer (copied into ctrl and the motor log)
        self._ff_zero = np.zeros(12) if options.servo_feedforward == "none" else None
        """servo_feedforward none: the servo law's ff (a position loop that sees only the goals)."""
        self._torque_key = np.ones(12, dtype=bool).tobytes()
        self.arms: dict[str, SimArm] = {
            "left": SimArm(self, "left", slice(0, 6)),
            "right": SimArm(self, "right", slice(6, 12)),
        }
        self.clock = VirtualClock(0.0, on_advance=self._on_advance)
        self._rng = np.random.default_rng(seed)
        self.steps = 0
        self.stepped_total = 0
        self.flight_steps = 0
        self._prepared = False
        self._rec = TrailRecorder(experiment.task.ball.radius)
        self.spawn_point = np.zeros(3)
        self.motor_log: list[tuple[list[float] | None, int]] | None = None
        """Set to a list to record every tick's servo velocities (``None``: a flight-model tick) and step
        count (``hilrt bench sim``)."""
        self._read_joints()

    # -- the Backend protocol ------------------------------------------------------------------------------
    def reseed(self, seed: int) -> None:
        self._rng = np.random.default_rng(seed)

    def hold_point(self, side: str, q: np.ndarray | None = None) -> np.ndarray:
        """Where that gripper holds the ball's centre, robot frame, shape (3,) (from the joints ``q`` (12,),
        default the present ones)."""
        q = self.q if q is None else q
        sl = slice(0, 6) if side == "left" else slice(6, 12)
        pose = kinematics.fk(q[sl], side=side, robot_cfg=self.experiment.robot)
        return pose[:3, 3] + pose[:3, :3] @ rm.gripper_hold_point(side)

    async def prepare(self, plan: WaypointPlan) -> None:
        """Arms at the plan's start pose, the ball spawned between the grippers, settled for ``settle_time``."""
        for s in SIDES:
            names = tuple(plan.joint_names[s])
            if names != rm.joint_names(s):
                raise ValueError(f"plan joints for {s} are {names}, expected {rm.joint_names(s)}")
        q0 = np.concatenate([np.asarray(plan.start(s), dtype=float) for s in SIDES])
        spawn = 0.5 * (self.hold_point("left", q0) + self.hold_point("right", q0))
        if self.options.spawn_noise > 0:
            spawn = spawn + self._rng.normal(0.0, self.options.spawn_noise, 3)
        self._flying = False
        self.scene.reset(q0, spawn)
        self.spawn_point = spawn
        self.target[:] = q0
        self.ff[:] = 0.0
        self.torque[:] = True
        for arm in self.arms.values():
            arm.reset()
        self._read_joints()
        self.steps = 0
        for _ in range(round(self.options.settle_time * self.hz / self.substeps)):
            self._tick(self.substeps, record=False)
        self._start_throw()

    async def launch(
        self, xyz: np.ndarray, velocity: np.ndarray | None = None, q: dict[str, np.ndarray] | None = None
    ) -> None:
        """Instead of :meth:`prepare`: the ball free at ``xyz`` with ``velocity``, the arms holding ``q``."""
        q = q or {s: np.zeros(6) for s in SIDES}
        q12 = np.concatenate([q["left"], q["right"]])
        self._flying = False
        self.scene.reset(
            q12, np.asarray(xyz, dtype=float), None if velocity is None else np.asarray(velocity)
        )
        self.spawn_point = np.asarray(xyz, dtype=float)
        self.target[:] = q12
        self.ff[:] = 0.0
        self.torque[:] = True
        self._read_joints()
        self._start_throw()

    def _start_throw(self) -> None:
        self.steps = 0
        self._next_check = 0
        self._rec = TrailRecorder(self.experiment.task.ball.radius)
        self.clock = VirtualClock(0.0, on_advance=self._on_advance)
        self._record()
        self._prepared = True

    async def finish(self) -> BallTrail:
        """Keep the arms where they are and step until the ball lands, rests, leaves the scene or time runs out.

        With ``flight_world`` the ball flies in a model without the robot (:class:`FlightScene`) once it has
        left the robot, the arms rest and it is clear of every robot geom; it comes back before it can be
        within reach again (:meth:`_update_flight`). A resting arm that holds does not move, so the flight is
        the same as beside the arms (tested), at a fraction of the cost."""
        if not self._prepared:
            raise RuntimeError("finish() before prepare()")
        o, rec = self.options, self._rec
        self.ff[:] = 0.0
        t_end = self.steps / self.hz
        rest_needed = max(1, round(o.rest_time * self.hz / self.substeps))
        rest = 0
        extent, rest2 = o.scene_extent, o.rest_speed**2
        flight = self.flight is not None
        n = self.substeps
        tick = n / self.hz
        fast = n == self.trail_every  # a flight tick is one mj_step call and one trail sample
        # The flight tick's objects, fetched once (MuJoCo's data arrays are views on buffers that stay put).
        fm, fd = (self.flight.model, self.flight.data) if flight else (None, None)
        f_pos, f_vel = self.flight.ball_views if flight else (None, None)
        step, record, hz = mujoco.mj_step, rec.record, self.hz
        while rec.landing is None:
            t = self.steps / self.hz
            released = not rec.contact[-1]
            if t - t_end >= o.max_flight_time or (not released and t - t_end >= o.max_hold_time):
                break
            x, y, z = rec.xyz[-1]
            if abs(x) > extent or abs(y) > extent or z < -1.0:
                break
            vx, vy, vz = rec.vel[-1]
            v2 = vx * vx + vy * vy + vz * vz
            rest = rest + 1 if v2 < rest2 else 0
            if released and rest >= rest_needed:
                break
            if flight and released:
                if self._flying:  # the robot rests: the ball's path per tick is at most (speed + g·tick)·tick
                    self._clear -= (math.sqrt(v2) + 9.81 * tick) * tick
                    if self._clear <= 0.0:
                        self._update_flight()
                else:
                    self._update_flight()
            if self._flying and fast:  # the flight tick of _tick, inlined
                if self.motor_log is not None:
                    self.motor_log.append((None, n))
                step(fm, fd, n)
                self.steps += n
                self.stepped_total += n
                self.flight_steps += n
                record(self.steps / hz, f_pos.tolist(), f_vel.tolist(), False)
            else:
                self._tick(n, record=True)
        if self._flying:  # the ball back in the robot's model, where it ended
            self.flight.give(self.scene)
            self._flying = False
        self._prepared = False
        return rec.trail()

    def _update_flight(self) -> None:
        """Hand the released ball to the flight model once it is out of the robot's reach; take it back before
        it is not.

        Out of reach: the arms at rest (a resting arm that holds does not move: from then on the robot is not
        stepped) and no robot geom within twice ``reach`` of the ball, where ``reach`` is 1 cm plus the
        distance the ball covers in two control ticks. It comes back as soon as a robot geom is within
        ``reach``. Distances are exact (``mj_geomDistance``) for the geoms whose bounding spheres are close;
        in flight :meth:`finish` calls it again only once the ball can have covered the distance it was clear
        by (``_clear``, its path length bounded by (speed + g·tick)·tick per tick: the robot rests)."""
        v = self._rec.vel[-1]
        speed = math.sqrt(v[0] ** 2 + v[1] ** 2 + v[2] ** 2)
        tick = self.substeps / self.hz
        reach = 0.01 + 2.0 * tick * speed
        p = self._rec.xyz[-1]
        sc = self.scene
        if not self._flying:
            if self.steps < self._next_check or float(np.abs(self.qd).max()) > self.options.rest_joint_speed:
                return
            centres, radii = sc.robot_spheres()
            gap = self._nearest(p, centres, radii, 2.0 * reach)
            if gap <= 2.0 * reach:
                # Not before the ball can have covered the missing distance (at its speed + 1 m/s): a later
                # hand-over changes nothing but the cost.
                ticks = int((2.0 * reach - gap) / ((speed + 1.0) * tick))
                self._next_check = self.steps + ticks * self.substeps
                return
            self._robot_spheres = (centres, radii)
            self.flight.take(sc)
            self._flying = True
            self._clear = gap - reach
            return
        assert self._robot_spheres is not None
        gap = self._nearest(p, *self._robot_spheres, FLIGHT_HORIZON)
        if gap <= reach:
            self.flight.give(sc)
            self._flying = False
        else:
            self._clear = gap - reach

    def _nearest(self, p: list[float], centres: np.ndarray, radii: np.ndarray, within: float) -> float:
        """A lower bound of the distance from the ball at ``p`` to the nearest robot geom, exact if it is less
        than ``within``; the robot as it is in the scene's data now."""
        gap = np.sqrt(((centres - np.asarray(p)) ** 2).sum(1)) - radii - self._ball_r
        close = np.flatnonzero(gap <= within)
        if not len(close):
            return float(gap.min())
        sc = self.scene
        m, d, ball = sc.model, sc.data, sc.ball_geom
        d.geom_xpos[ball] = p  # a sphere: its centre is all mj_geomDistance needs (every step recomputes it)
        ids = sc.robot_ids[close]
        margin = m.geom_margin  # once: each access to a model field builds a new array
        return min(mujoco.mj_geomDistance(m, d, ball, int(g), within + 0.01, None) - margin[g] for g in ids)

    def close(self) -> None:
        """Nothing to disconnect (MuJoCo's model and data are plain objects); for ``with`` and symmetry."""

    def __enter__(self) -> MuJoCoBackend:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def bare_baseline(self) -> BareReplay:
        """The same models stepped by plain ``mujoco`` calls, to replay :attr:`motor_log` (``hilrt bench sim``)."""
        return BareReplay(self.experiment, self.options)

    @property
    def in_contact(self) -> bool:
        return bool(self._rec.contact and self._rec.contact[-1])

    # -- stepping ------------------------------------------------------------------------------------------
    def _on_advance(self, t_from: float, t_to: float) -> None:
        n = round(t_to * self.hz) - self.steps
        while n > 0:
            k = min(n, self.substeps)
            self._tick(k, record=True)
            n -= k

    def _tick(self, n: int, record: bool) -> None:
        """One servo update, then ``n`` physics steps (of the flight model, without servos, while the ball
        flies there), and a trail sample where one falls due."""
        if self._flying:
            if self.motor_log is not None:
                self.motor_log.append((None, n))
            m, d = self.flight.model, self.flight.data
            self.flight_steps += n
        else:
            sc = self.scene
            m, d = sc.model, sc.data
            views = sc.arm_views
            # The servo law straight into the actuators' controls where they are one slice (else via a buffer).
            v = servo_velocity(
                self.q,
                self.target,
                self.ff if self._ff_zero is None else self._ff_zero,
                self.options.servo_kp,
                self.v_max,
                self._v if views is None else views[3],
                self._v_min,
            )
            if self.motor_log is not None:
                self.motor_log.append((v.tolist(), n))
            if views is None:
                d.ctrl[sc.asl] = v
            key = self.torque.tobytes()
            if key != self._torque_key:  # a disabled (limp) joint: no torque from its servo
                self._torque_key = key
                limit = np.where(self.torque, sc.effort, 0.0)
                m.actuator_forcerange[sc.act, 1] = limit
                m.actuator_forcerange[sc.act, 0] = -limit
        every = self.trail_every
        if not record or (n == every and self.steps % every == 0):
            mujoco.mj_step(m, d, n)  # the usual tick: one call, its trail sample at the end
            self.steps += n
            if record:
                self._record()
        else:
            for _ in range(n):
                mujoco.mj_step(m, d)
                self.steps += 1
                if self.steps % every == 0:
                    self._record()
        self.stepped_total += n
        if not self._flying:
            self._read_joints()

    def _read_joints(self) -> None:
        sc = self.scene
        views = sc.arm_views
        if views is not None:
            self.q[:], self.qd[:], self.tau[:] = views[0], views[1], views[2]
            return
        d = sc.data
        self.q[:] = d.qpos[sc.qsl]
        self.qd[:] = d.qvel[sc.dsl]
        self.tau[:] = d.actuator_force[sc.asl]

    def _record(self) -> None:
        t = self.steps / self.hz
        if self._flying:
            pos, vel = self.flight.ball_views
            self._rec.record(t, pos.tolist(), vel.tolist(), False)
            return
        sc = self.scene
        pos, vel = sc.ball_views
        at = pos.tolist()
        self._rec.record(t, at, vel.tolist(), sc.touching(at))


def make_backend(options: MuJoCoOptions, *, experiment: ExperimentConfig, seed: int = 0) -> MuJoCoBackend:
    """The plugin factory (``backend: {name: mujoco, …}``)."""
    return MuJoCoBackend(options, experiment, seed)


__all__ = ["MuJoCoBackend", "make_backend"]
