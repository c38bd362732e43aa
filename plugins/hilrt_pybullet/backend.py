"""The ``pybullet`` backend: a :class:`~hilrt.runtime.backend.Backend` on a virtual clock.

One episode::

    await backend.prepare(plan)      # arms reset to the start pose, ball spawned between the grippers, settled
    await Runtime(backend.arms, backend.clock, cfg.runtime).execute(plan)   # physics steps in on_advance
    trail = await backend.finish()   # arms hold; the ball flies until it lands, rests or leaves the scene

Time: the backend's :class:`~hilrt.runtime.VirtualClock` starts at 0 at the throw (after settling). Each time
it advances, :meth:`PyBulletBackend._on_advance` runs the servos once per control tick and steps the physics
an integer number of substeps (``physics_hz / runtime.rate_hz``), recording the ball every
``physics_hz / trail_hz`` steps. Nothing here renders unless a video or the GUI was asked for.
"""

from __future__ import annotations

import math
import time
from collections import deque

import numpy as np
import pybullet as p

from hilrt.config import ConfigError, ExperimentConfig
from hilrt.motion import robot_model as rm
from hilrt.runtime.ball_trail import TrailRecorder
from hilrt.runtime.sim_arm import SimArm, hold_missed, servo_velocity
from hilrt.types import SIDES, BallTrail, Perturbation, WaypointPlan
from hilrt_pybullet.bare import BareReplay
from hilrt_pybullet.options import PyBulletOptions
from hilrt_pybullet.render import check_mp4, render_view, write_video
from hilrt_pybullet.world import FlightWorld, World, ball_state, set_ball_contact, set_ball_state

try:
    from hilrt.runtime import VirtualClock  # type: ignore[attr-defined]
except ImportError:  # the runtime package exports it once built; the module is there already
    from hilrt.runtime.virtual_clock import VirtualClock


def _ratio(a: float, b: float, what: str) -> int:
    n = round(a / b)
    if n < 1 or abs(n * b - a) > 1e-6 * a:
        raise ConfigError(f"backend: {what} ({a:g} / {b:g}) must be a whole number")
    return int(n)


class PyBulletBackend:
    """The simulated dual-arm robot, ball and hoop (see the module docstring).

    Args:
        options: :class:`~hilrt_pybullet.options.PyBulletOptions`.
        experiment: the experiment (robot mounting, task: hoop and ball, runtime rate).
        seed: seeds the spawn noise (``options.spawn_noise``); :meth:`reseed` sets it per rollout.

    Attributes:
        world: the :class:`~hilrt_pybullet.world.World` (PyBullet client and ids).
        q, qd, tau: arrays, shape (12,): both arms' measured joints after the last tick (left then right).
        target, ff: arrays, shape (12,): the servos' commanded positions and velocity feed-forward.
        steps: physics steps since the throw started.
    """

    name = "pybullet"
    realtime = False

    def __init__(self, options: PyBulletOptions, experiment: ExperimentConfig, seed: int = 0) -> None:
        self.options = options
        self.experiment = experiment
        self.hz = float(options.physics_hz)
        self.substeps = _ratio(self.hz, experiment.runtime.rate_hz, "physics_hz / runtime.rate_hz")
        self.trail_every = _ratio(self.hz, options.trail_hz, "physics_hz / trail_hz")
        self.world = World(experiment, options)
        self.q = np.zeros(12)
        self.qd = np.zeros(12)
        self.tau = np.zeros(12)
        self.target = np.zeros(12)
        self.ff = np.zeros(12)
        self.torque = np.ones(12, dtype=bool)
        self._forces_key = b""
        self._forces_list: list[float] = []
        self.v_max = np.concatenate([rm.VELOCITY, rm.VELOCITY])
        self._v_min = -self.v_max
        self._v = np.zeros(12)  # the servo law's output, reused every tick
        self._ff_zero = np.zeros(12) if options.servo_feedforward == "none" else None
        """servo_feedforward none: the servo law's ff (a position loop that sees only the goals)."""
        self.arms: dict[str, SimArm] = {
            "left": SimArm(self, "left", slice(0, 6)),
            "right": SimArm(self, "right", slice(6, 12)),
        }
        self.clock = VirtualClock(0.0, on_advance=self._on_advance)
        self._rng = np.random.default_rng(seed)
        self._delayed: deque[tuple[np.ndarray, np.ndarray]] = deque(maxlen=1)
        self.steps = 0
        self.stepped_total = 0
        self.flight_steps = 0
        """Physics steps run in the flight world (diagnostics; all rollouts)."""
        self._prepared = False
        self._reset_trail()
        self._frames: list[np.ndarray] = []
        self._next_frame_t = 0.0
        self._wall0 = 0.0
        self.motor_log: list[tuple[list[float] | None, int]] | None = None
        """Set to a list to record every tick's servo velocities (None: the ball flew in the flight world) and
        step count
        (``hilrt bench sim`` replays them in bare PyBullet)."""
        self._kp = float(options.servo_kp)
        self._flight: FlightWorld | None = None
        self._flying = False
        self._robot_box: tuple[list[float], list[float]] = ([0.0] * 3, [0.0] * 3)
        """The box around the resting robot grown by the ball's radius, while the ball flies."""
        self._ball_r = experiment.task.ball.radius
        self._renders = self.world.gui or options.video_path is not None
        """Something renders the robot's world inside a tick (the GUI, a video): then it shows the flying ball."""
        self._read_joints()

    # -- perturbations (``perturb:``; hilrt.learn.perturb draws them) -------------------------------------
    _perturbation: Perturbation | None = None
    _contact_now: tuple[float, float, float] | None = None

    def perturb(self, perturbation: Perturbation | None) -> None:
        """Vary the next rollout (None: as configured): the ball's spawn point between the grippers, the servos'
        position gain, a command latency (whole control ticks: the servos act on the target of that many ticks
        before), missed ticks (per arm and tick, with probability ``missed_ticks``, the servos keep the command
        they acted on the tick before) and the ball's contact stiffness, damping and friction. Camera noise is
        not modelled here (the reward uses the simulator's trail)."""
        self._perturbation = perturbation
        o = self.options
        f = perturbation or Perturbation()
        contact = (
            o.contact_stiffness * f.contact_stiffness,
            o.contact_damping * f.contact_damping,
            o.ball_friction * f.friction,
        )
        if contact != (self._contact_now or (o.contact_stiffness, o.contact_damping, o.ball_friction)):
            set_ball_contact(self.world.cid, self.world.ball, *contact)
            if self._flight is not None:
                set_ball_contact(self._flight.cid, self._flight.ball, *contact)
        self._contact_now = contact
        self._kp = o.servo_kp * f.servo_gain
        self._latency_ticks = round(f.latency * self.experiment.runtime.rate_hz)
        self._delayed = deque(maxlen=self._latency_ticks + 1)
        self._missed = f.missed_ticks
        self._tick_rng = np.random.default_rng(f.tick_seed) if f.missed_ticks > 0 else None

    @staticmethod
    def perturb_ignored(cfg: object) -> list[str]:
        """The ``perturb:`` keys this backend does not model."""
        return ["camera_noise"] if getattr(cfg, "camera_noise", 0.0) > 0 else []

    _latency_ticks = 0
    _missed = 0.0
    _tick_rng: np.random.Generator | None = None
    _acted: tuple[np.ndarray, np.ndarray] | None = None  # the command the servos acted on last (missed_ticks)

    # -- the Backend protocol ------------------------------------------------------------------------------
    def reseed(self, seed: int) -> None:
        """Seed the next rollout's random choices (spawn noise); the physics itself is deterministic."""
        self._rng = np.random.default_rng(seed)

    async def prepare(self, plan: WaypointPlan) -> None:
        """Reset the world, put the arms at the plan's start pose, spawn the ball between the grippers and let
        it settle in the squeeze for ``settle_time`` (not part of the trail); the clock restarts at 0."""
        w = self.world
        w.restore()
        start = {s: np.asarray(plan.start(s), dtype=float) for s in SIDES}
        for s in SIDES:
            names = tuple(plan.joint_names[s])
            if names != rm.joint_names(s):
                raise ValueError(f"plan joints for {s} are {names}, expected {rm.joint_names(s)}")
        w.reset_arms(start)
        q0 = np.concatenate([start["left"], start["right"]])
        self.target[:] = q0
        self.ff[:] = 0.0
        self.torque[:] = True
        for arm in self.arms.values():
            arm.reset()
        spawn = 0.5 * (w.hold_point("left") + w.hold_point("right"))
        if self.options.spawn_noise > 0:
            spawn = spawn + self._rng.normal(0.0, self.options.spawn_noise, 3)
        if self._perturbation is not None:
            spawn = spawn + np.asarray(self._perturbation.ball_offset, dtype=float)
        self._delayed.clear()
        self._acted = None
        w.place_ball(spawn)
        self.spawn_point = spawn
        self._read_joints()
        self.steps = 0
        self._reset_trail()
        settle = round(self.options.settle_time * self.hz / self.substeps)
        for _ in range(settle):
            self._tick(self.substeps, record=False)
        self._start_throw()

    async def launch(
        self,
        xyz: np.ndarray,
        velocity: np.ndarray | None = None,
        q: dict[str, np.ndarray] | None = None,
    ) -> None:
        """Instead of :meth:`prepare`: the ball free at ``xyz`` with ``velocity`` (robot frame), the arms
        holding ``q`` (default: the zero pose); then :meth:`finish` follows its flight. For drop tests of the
        hoop and ground truth for the camera."""
        w = self.world
        w.restore()
        q = q or {s: np.zeros(6) for s in SIDES}
        w.reset_arms(q)
        self.target[:] = np.concatenate([q["left"], q["right"]])
        self.ff[:] = 0.0
        self.torque[:] = True
        w.place_ball(np.asarray(xyz, dtype=float))
        if velocity is not None:
            p.resetBaseVelocity(w.ball, list(map(float, velocity)), [0, 0, 0], physicsClientId=w.cid)
        self.spawn_point = np.asarray(xyz, dtype=float)
        self._read_joints()
        self._start_throw()

    def _start_throw(self) -> None:
        self._flying = False
        self.steps = 0
        self._reset_trail()
        self._frames = []
        self._next_frame_t = 0.0
        self._wall0 = time.perf_counter()
        self.clock = VirtualClock(0.0, on_advance=self._on_advance)
        self._record()
        self._prepared = True

    async def finish(self) -> BallTrail:
        """Keep the arms where they are and step until the ball lands, rests, leaves the scene or time runs out.

        With ``flight_world`` the ball flies in a world without the robot (:class:`FlightWorld`) once it has
        left the robot, the arms rest and it is clear of every link; it comes back before it can be within
        reach again (:meth:`_update_flight`). A resting arm that holds does not move, so the flight is the
        same as beside the arms, at a fraction of the cost."""
        if not self._prepared:
            raise RuntimeError("finish() before prepare()")
        o = self.options
        self.ff[:] = 0.0
        t_end = self.steps / self.hz
        rest_ticks_needed = max(1, round(o.rest_time * self.hz / self.substeps))
        rest_ticks = 0
        rec, hz, substeps, flight_world = self._rec, self.hz, self.substeps, o.flight_world
        extent, rest_speed2 = o.scene_extent, o.rest_speed**2
        while rec.landing is None:
            t = self.steps / hz
            released = not rec.contact[-1]
            if t - t_end >= o.max_flight_time or (not released and t - t_end >= o.max_hold_time):
                break
            x, y, z = rec.xyz[-1]
            if abs(x) > extent or abs(y) > extent or z < -1.0:
                break
            vx, vy, vz = rec.vel[-1]
            rest_ticks = rest_ticks + 1 if vx * vx + vy * vy + vz * vz < rest_speed2 else 0
            if released and rest_ticks >= rest_ticks_needed:
                break
            if flight_world and (released or self._flying):
                self._update_flight(released)
            self._tick(substeps, record=True)
        if self._flying:  # the ball back in the robot's world, where it ended
            w = self.world
            set_ball_state(w.cid, w.ball, ball_state(self._flight.cid, self._flight.ball))
            self._flying = False
        self._prepared = False
        trail = self._trail()
        if o.video_path is not None:
            write_video(self._frames, o.video_path, o.video_fps)
        return trail

    def _update_flight(self, released: bool) -> None:
        """Hand the ball to the flight world once it is out of the robot's reach; take it back before it is not.

        Out of reach: released, the arms at rest (a resting arm that holds does not move: from then on the
        robot is not stepped), and no robot geometry within twice ``reach`` of the ball's surface, where
        ``reach`` is 1 cm plus the distance the ball covers in two control ticks. It comes back as soon as
        any robot geometry is within ``reach`` (checked exactly only near the box around the resting robot).
        The flight world has the same floor and hoop, so the flight is the same (tested: bit-identical
        trails)."""
        w = self.world
        if not self._flying and (
            not released or float(np.abs(self.qd).max()) > self.options.rest_joint_speed
        ):
            return
        v = self._rec.vel[-1]
        reach = 0.01 + 2.0 * self.substeps / self.hz * math.sqrt(v[0] ** 2 + v[1] ** 2 + v[2] ** 2)
        if not self._flying:
            if p.getClosestPoints(w.ball, w.robot, 2.0 * reach, physicsClientId=w.cid):
                return
            if self._flight is None:
                self._flight = FlightWorld(self.experiment, self.options)
                if self._contact_now is not None:  # perturbed: the same ball in both worlds
                    set_ball_contact(self._flight.cid, self._flight.ball, *self._contact_now)
            self._flight.take(ball_state(w.cid, w.ball))
            lo, hi = w.robot_box()
            self._robot_box = ((lo - self._ball_r).tolist(), (hi + self._ball_r).tolist())
            self._flying = True
            return
        x, (lo, hi) = self._rec.xyz[-1], self._robot_box
        if (
            lo[0] - reach < x[0] < hi[0] + reach
            and lo[1] - reach < x[1] < hi[1] + reach
            and lo[2] - reach < x[2] < hi[2] + reach
        ):
            f = self._flight
            state = ball_state(f.cid, f.ball)
            p.resetBasePositionAndOrientation(w.ball, state[0], state[1], physicsClientId=w.cid)
            if p.getClosestPoints(w.ball, w.robot, reach, physicsClientId=w.cid):
                set_ball_state(w.cid, w.ball, state)
                self._flying = False

    def close(self) -> None:
        """Disconnect the PyBullet clients (also on leaving ``with backend:``)."""
        self.world.close()
        if self._flight is not None:
            self._flight.close()

    def bare_baseline(self) -> BareReplay:
        """The same scene in plain pybullet, to replay :attr:`motor_log` (``hilrt bench sim``)."""
        return BareReplay(self.experiment, self.options)

    def __enter__(self) -> PyBulletBackend:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- stepping ------------------------------------------------------------------------------------------
    def _on_advance(self, t_from: float, t_to: float) -> None:
        n = round(t_to * self.hz) - self.steps
        while n > 0:
            k = min(n, self.substeps)
            self._tick(k, record=True)
            n -= k

    def _miss_ticks(self, target: np.ndarray, ff: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """This tick's command after ``missed_ticks``: each arm misses with that probability, independently (so
        the arms also drift apart, as a loaded host's do)."""
        if self._acted is not None:
            drop = self._tick_rng.random(2) < self._missed  # type: ignore[union-attr]
            target, ff = hold_missed(target, ff, self._acted, drop)
        self._acted = (target.copy(), ff.copy())
        return target, ff

    def _tick(self, n: int, record: bool) -> None:
        """One servo update, then ``n`` physics steps (of the flight world, without servos, while the ball
        flies there)."""
        every = self.trail_every
        step = p.stepSimulation
        steps = self.steps
        if self._flying:  # the robot rests and is not stepped (see _update_flight)
            if self.motor_log is not None:
                self.motor_log.append((None, n))
            cid = self._flight.cid
            for _ in range(n):
                step(physicsClientId=cid)
                steps += 1
                if record and steps % every == 0:
                    self.steps = steps
                    self._record_flight()
            self.flight_steps += n
        else:
            w = self.world
            cid = w.cid
            target, ff = self.target, self.ff
            if self._latency_ticks:
                # The servos act on the command of _latency_ticks control ticks before (bus latency).
                self._delayed.append((target.copy(), ff.copy()))
                target, ff = self._delayed[0]
            if self._tick_rng is not None:
                target, ff = self._miss_ticks(target, ff)
            if self._ff_zero is not None:
                ff = self._ff_zero
            v = servo_velocity(self.q, target, ff, self._kp, self.v_max, self._v, self._v_min).tolist()
            if self.motor_log is not None:
                self.motor_log.append((v, n))
            p.setJointMotorControlArray(
                w.robot, w.all_joints, p.VELOCITY_CONTROL, targetVelocities=v, forces=self._forces(), physicsClientId=cid
            )  # fmt: skip
            for _ in range(n):
                step(physicsClientId=cid)
                steps += 1
                if record and steps % every == 0:
                    self.steps = steps
                    self._record_robot()
            self._read_joints()
        self.steps = steps
        self.stepped_total += n
        if self._renders:
            self._render(record)

    def _render(self, record: bool) -> None:
        """The GUI's pacing and the video's frames, after a tick."""
        w = self.world
        if w.gui and self.options.gui_realtime:
            lag = self._wall0 + self.steps / self.hz - time.perf_counter()
            if lag > 0:
                time.sleep(lag)
        if record and self.options.video_path is not None and self.steps / self.hz >= self._next_frame_t:
            self._frames.append(render_view(w, self.options.view))
            self._next_frame_t += 1.0 / self.options.video_fps

    def _forces(self) -> list[float]:
        """Torque limits as a list, recomputed only when enable/disable changed the torque flags."""
        key = self.torque.tobytes()
        if key != self._forces_key:
            self._forces_key = key
            self._forces_list = (self.world.effort * self.torque).tolist()
        return self._forces_list

    def _read_joints(self) -> None:
        w = self.world
        pos, vel, _, tau = zip(*p.getJointStates(w.robot, w.all_joints, physicsClientId=w.cid), strict=True)
        self.q[:] = pos
        self.qd[:] = vel
        self.tau[:] = tau

    # -- the ball's trail ----------------------------------------------------------------------------------
    def _reset_trail(self) -> None:
        self._rec = TrailRecorder(self.experiment.task.ball.radius)

    def _record(self) -> None:
        if self._flying:
            self._record_flight()
        else:
            self._record_robot()

    def _record_robot(self) -> None:
        w = self.world
        cid, ball = w.cid, w.ball
        pos, _ = p.getBasePositionAndOrientation(ball, physicsClientId=cid)
        vel, _ = p.getBaseVelocity(ball, physicsClientId=cid)
        touching = bool(p.getContactPoints(bodyA=ball, bodyB=w.robot, physicsClientId=cid))
        self._rec.record(self.steps / self.hz, pos, vel, touching)

    def _record_flight(self) -> None:
        """A sample of the ball in the flight world: out of the robot's reach (see _update_flight), so no
        contact to look for."""
        f = self._flight
        pos, orn = p.getBasePositionAndOrientation(f.ball, physicsClientId=f.cid)
        vel, _ = p.getBaseVelocity(f.ball, physicsClientId=f.cid)
        if self._renders:  # the robot's world shows the ball where it flies (the GUI, the video)
            w = self.world
            p.resetBasePositionAndOrientation(w.ball, pos, orn, physicsClientId=w.cid)
        self._rec.record(self.steps / self.hz, pos, vel, False)

    def _trail(self) -> BallTrail:
        return self._rec.trail()

    @property
    def in_contact(self) -> bool:
        """Whether the ball touched the robot at the last trail sample."""
        return bool(self._rec.contact and self._rec.contact[-1])


def make_backend(options: PyBulletOptions, *, experiment: ExperimentConfig, seed: int = 0) -> PyBulletBackend:
    """The plugin factory (``backend: {name: pybullet, …}``)."""
    if options.video_path is not None and options.video_path.suffix.lower() == ".mp4":
        check_mp4()
    return PyBulletBackend(options, experiment, seed)


__all__ = ["PyBulletBackend", "make_backend"]
