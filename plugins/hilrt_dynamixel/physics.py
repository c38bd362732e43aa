"""The emulator's physics mode: twelve emulated servos that are the joints of the PyBullet robot.

:class:`PhysicsTwin` owns one :class:`hilrt_pybullet.world.World` (robot, hoop, floor, ball, the same scene
the simulation backend throws in) plus the ball stand, and two :class:`~hilrt_dynamixel.emulator.ServoBusEmulator`
buses (left and right arm, ids 1..6 each, legacy PRO tables) on their own pseudo-terminals. A thread steps
the physics on the wall clock at ``physics_hz``; every step each joint's velocity motor gets the servo law

    v = clip(ff + kp·(goal − q), ±v_max),   force ≤ effort   (0 with Torque Enable = 0: a limp joint)

with ``goal`` = the Goal Position register, ``ff`` = 0 by default (a PRO in position mode has no velocity input:
``backend.physics.servo_feedforward: none``) or, with ``command``, the goals' rate (:func:`goal_rate`: an
estimate of what the simulation's servos get as the command's velocity), ``kp`` from the Position P Gain
register, ``v_max`` from Goal Velocity / Velocity Limit (capped at the joint's physical limit) and ``effort``
from Torque Limit. Present Position, Velocity and Current are the simulated joint's. The servos' register
handling (packets, errors, replies) is the emulator's own, so the driver sees the bytes a real chain of servos
sends.

Side channels, none of which the robot's software uses (they are the "world" around the robot):

- a scene-state block (:class:`SceneState`, an mmap'd file) written every step: time, the 12 joints, the ball's
  pose. The twin camera's renderer reads it to draw the scene as it is at its capture instant.
- a control socket (Unix, JSON lines): put the ball back on its stand (what a person does on the robot),
  ground-truth ball trail for measurements and tests, perturbations (servo gains, bus latency).

Run it with ``hilrt dxl emulate --physics pybullet --link PATH_LEFT --link PATH_RIGHT [--gui]`` or let the
dynamixel backend start it (``backend.twin: true``). Docs: docs/twin.md.
"""

from __future__ import annotations

import contextlib
import json
import logging
import mmap
import os
import socket
import struct
import sys
import threading
import time
from collections import deque
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from hilrt.config import ExperimentConfig
from hilrt.dropped import logged
from hilrt.motion import robot_model as rm
from hilrt.types import SIDES
from hilrt_dynamixel import control_table as ct
from hilrt_dynamixel.emulator import ServoBusEmulator
from hilrt_dynamixel.servo_model import ServoCommand, ServoSample

log = logging.getLogger("hilrt.dynamixel")

POSITION_P_GAIN_DEFAULT = 32
"""The Position P Gain register value that means the simulation's ``servo_kp`` (inferred mapping: kp ∝
register; 0, the emulator's power-on value, also means ``servo_kp``)."""
FF_SAMPLES = 4
"""Goal writes the feed-forward rate is fitted over (the last four: 12 ms at 250 Hz)."""
FF_WINDOW = 0.012
"""Goal writes further apart than this (s, 3 control periods) give no feed-forward: a hold, not a motion."""
HAND_KP = 50.0
"""/s: how firmly the people's hands (``PhysicsTwin.hand``) pull a limp joint onto the hand trajectory."""


def goal_rate(t: Sequence[float], goal: Sequence[float]) -> float:
    """The goals' rate, rad/s: the least-squares slope of the last writes' ``goal`` (rad) over their arrival
    times ``t`` (s); 0 for fewer than two writes.

    The goals are the plan sampled at each tick's wake-up and they arrive after the tick's sync read, so the
    interval between two writes jitters by milliseconds: the difference of two writes (or a second-order one)
    is off by tens of percent (spikes of ±3 rad/s where the command's velocity was 1.5 were measured), a slope
    over four writes by a few (tests/test_twin_servo_rate.py; docs/twin.md).

    >>> round(goal_rate([0.0, 0.004, 0.008, 0.012], [0.0, 0.008, 0.016, 0.024]), 9)
    2.0
    """
    ts = np.asarray(t, dtype=float)
    if ts.size < 2:
        return 0.0
    gs = np.asarray(goal, dtype=float)
    ts = ts - ts.mean()
    return float(np.dot(ts, gs - gs.mean()) / max(float(np.dot(ts, ts)), 1e-12))


# ------------------------------------------------------------------------------------------ the scene state
class SceneState:
    """The twin's scene in a small shared file, written by the physics thread, read by the camera renderer.

    Layout (little-endian): ``seq`` uint64 (odd while a write is in progress), ``t`` float64 (wall time,
    ``time.monotonic()``), ``q`` 12 × float64 (left joints 1-6, right joints 1-6, rad), ``ball`` 7 × float64
    (x y z, quaternion x y z w). A reader retries until ``seq`` is even and unchanged around its copy.
    """

    FMT = "<Qd12d7d"
    SIZE = struct.calcsize(FMT)

    def __init__(self, path: str | os.PathLike[str], create: bool = False) -> None:
        self.path = Path(path)
        if create:
            with open(self.path, "wb") as f:
                f.write(b"\0" * self.SIZE)
        self._f = open(self.path, "r+b")  # noqa: SIM115 (kept open for the mmap's lifetime)
        self._m = mmap.mmap(self._f.fileno(), self.SIZE)
        self._seq = 0

    def write(self, t: float, q: Sequence[float], ball: Sequence[float]) -> None:
        self._seq += 1
        struct.pack_into("<Q", self._m, 0, self._seq)
        struct.pack_into("<d12d7d", self._m, 8, t, *q, *ball)
        self._seq += 1
        struct.pack_into("<Q", self._m, 0, self._seq)

    def read(self) -> tuple[float, np.ndarray, np.ndarray]:
        """``(t, q (12,), ball (7,))``; t = 0 before the first write."""
        for _ in range(1000):
            s0 = struct.unpack_from("<Q", self._m, 0)[0]
            vals = struct.unpack_from("<d12d7d", self._m, 8)
            s1 = struct.unpack_from("<Q", self._m, 0)[0]
            if s0 == s1 and s0 % 2 == 0:
                return vals[0], np.array(vals[1:13]), np.array(vals[13:20])
            time.sleep(0)
        raise RuntimeError(f"scene state {self.path}: writer never finished a write")

    def close(self) -> None:
        # Called on every way out (finally, __exit__): it must not raise. The map and its file are closed
        # once each (closing twice is a no-op); an error here would be a bug, so it is logged, not raised.
        with logged(log, "twin scene state: close"):
            self._m.close()
        with logged(log, "twin scene state: close"):
            self._f.close()


# --------------------------------------------------------------------------------------------- the stand
STAND_POST_RADIUS = 0.006
STAND_PIN_RADIUS = 0.008
STAND_PIN_DIRECTIONS = np.array([[-0.084, 0.0, -0.110], [0.033, 0.090, -0.098], [0.033, -0.090, -0.098]])
"""Where the stand's three pins touch the ball, as directions from its centre (normalised below). Chosen
where the closing cradles' rods (and the posts) pass ≥ 2.8 cm away (computed over the sideways close of
:func:`hilrt.motion.pick.pick_sequence` at the default pick pose's tilt); the pins' triangle contains the
ball's centre with 3 cm to spare, so it rests on them."""


def stand_pins(ball_centre: np.ndarray, ball_radius: float) -> np.ndarray:
    """Centres of the stand's three pins for a ball resting with its centre at ``ball_centre``, shape (3, 3)."""
    d = STAND_PIN_DIRECTIONS / np.linalg.norm(STAND_PIN_DIRECTIONS, axis=1, keepdims=True)
    return np.asarray(ball_centre, dtype=float) + (ball_radius + STAND_PIN_RADIUS) * d


def make_stand(cid: int, ball_centre: np.ndarray, ball_radius: float) -> int:
    """The seed's ball stand (§4.3) in PyBullet client ``cid``: three pins under the ball, each on a thin post
    from the floor. Returns the body id."""
    import pybullet as p

    pins = stand_pins(ball_centre, ball_radius)
    shapes, radii, lengths, pos = [], [], [], []
    for x, y, z in pins:
        shapes += [p.GEOM_SPHERE, p.GEOM_CYLINDER]
        radii += [STAND_PIN_RADIUS, STAND_POST_RADIUS]
        lengths += [0.0, float(z)]
        pos += [[x, y, z], [x, y, z / 2]]
    kw = dict(shapeTypes=shapes, radii=radii, lengths=lengths, physicsClientId=cid)
    col = p.createCollisionShapeArray(collisionFramePositions=pos, **kw)
    vis = p.createVisualShapeArray(visualFramePositions=pos, **kw)
    body = p.createMultiBody(0, col, vis, basePosition=[0, 0, 0], physicsClientId=cid)
    for i in range(len(shapes)):
        p.changeVisualShape(body, -1, shapeIndex=i, rgbaColor=[0.25, 0.25, 0.3, 1], physicsClientId=cid)
    return body


# ------------------------------------------------------------------------------------------- the servos
class JointModel:
    """The :class:`~hilrt_dynamixel.servo_model.ServoModel` of one twin servo: joint ``j`` of the simulated robot.

    ``command`` mirrors what the servo is told into the twin's per-joint arrays (the physics thread applies
    them at its next step); ``sample`` returns the joint's latest simulated state. Both are called by the
    emulator's thread with its lock held and never block (no PyBullet call here).
    """

    def __init__(self, twin: PhysicsTwin, j: int, info: ct.ModelInfo) -> None:
        self.twin = twin
        self.j = j
        self.info = info
        self._hist: deque[tuple[float, float]] = deque(maxlen=FF_SAMPLES)

    def command(self, t: float, cmd: ServoCommand) -> None:
        tw, j = self.twin, self.j
        hist = self._hist
        if hist and t - hist[-1][0] > FF_WINDOW:
            hist.clear()  # a new motion after a hold
        # Every write counts: an unchanged goal pulls the rate to 0 (the simulation's servo stops feeding
        # forward as soon as its command stops moving).
        hist.append((t, cmd.goal))
        if tw.ff_mode == "rate":
            tw.ff[j] = goal_rate([h[0] for h in hist], [h[1] for h in hist])
        else:
            tw.ff[j] = 0.0
        tw.goal_t[j] = t
        tw.goal[j] = cmd.goal
        tw.torque[j] = cmd.torque
        gain = cmd.position_p / POSITION_P_GAIN_DEFAULT if cmd.position_p > 0 else 1.0
        tw.kp[j] = tw.servo_kp * gain
        tw.v_max[j] = min(cmd.velocity_cap, rm.VELOCITY[j % 6])

    def sample(self, t: float) -> ServoSample:
        tw, j = self.twin, self.j
        q = tw.q
        if q is None:
            return ServoSample(0.0, 0.0, 0.0)
        # Current from the joint's motor torque, continuous torque <-> the default Torque Limit (inferred).
        amps = tw.tau[j] / rm.EFFORT[j % 6] * self.info.torque_limit * self.info.current_unit_ma * 1e-3
        return ServoSample(float(q[j]), float(tw.qd[j]), float(amps))


# -------------------------------------------------------------------------------------------- the twin
class PhysicsTwin:
    """Two emulated buses backed by one PyBullet world, stepped on the wall clock (see the module docstring).

    Args:
        experiment: robot mounting, task (hoop, ball) and ``backend`` options (``physics`` / ``stand``).
        physics: options of the simulated world (:class:`hilrt_pybullet.options.PyBulletOptions` fields).
        stand: ball centre on the stand, robot frame, m (default: :func:`hilrt.motion.pick.default_stand`).
        ids: servo ids of joints 1..6 (both buses). return_delay: initial Return Delay Time register.
        baud: the servos' baud rate (the emulator answers only at it).
        gui: open PyBullet's window (when a display exists).
        state_path: where to write the :class:`SceneState` (default: a file in /dev/shm or the temp dir).
        control_path: the control socket's path (default: beside the state file).
    """

    def __init__(
        self,
        experiment: ExperimentConfig,
        physics: dict[str, Any] | None = None,
        stand: Sequence[float] | None = None,
        ids: Sequence[int] = (1, 2, 3, 4, 5, 6),
        return_delay: int = 250,
        baud: int = 3_000_000,
        gui: bool = False,
        state_path: str | None = None,
        control_path: str | None = None,
    ) -> None:
        from hilrt.motion.pick import default_stand, pick_sequence
        from hilrt_pybullet.options import PyBulletOptions
        from hilrt_pybullet.world import World

        self.experiment = experiment
        # A PRO in position mode is told Goal Positions only (shared/specs/dynamixel-pro.md: a position P loop
        # over a velocity PI loop, no velocity input), so the twin's servos default to the P servo; the
        # simulation's default ("command") is the ideal servo told the command's velocity.
        opts = PyBulletOptions(**{"servo_feedforward": "none", **(physics or {}), "gui": gui})
        self.options = opts
        self.hz = float(opts.physics_hz)
        self.control_period = 1.0 / experiment.runtime.rate_hz
        self.servo_kp = float(opts.servo_kp)
        self.world = World(experiment, opts)
        w = self.world
        r = experiment.task.ball.radius
        self.stand = np.asarray(stand if stand is not None else default_stand(experiment), dtype=float)
        self.stand_body = make_stand(w.cid, self.stand, r)
        n = 12
        self.q: np.ndarray | None = None
        self.qd = np.zeros(n)
        self.tau = np.zeros(n)
        self.goal = np.zeros(n)
        self.goal_t = np.zeros(n)
        self.ff = np.zeros(n)
        self.torque = np.zeros(n, dtype=bool)
        self.brake = np.ones(n, dtype=bool)
        """Until a joint's first Torque Enable the twin holds it where it started (the real arms rest on their
        frame when powered off; the twin does not model that rest), so the first pick starts from a known pose."""
        self.kp = np.full(n, self.servo_kp)
        self.v_max = np.concatenate([rm.VELOCITY, rm.VELOCITY])
        self.effort = np.concatenate([rm.EFFORT, rm.EFFORT])
        self.v_joint = np.concatenate([rm.VELOCITY, rm.VELOCITY])
        self.kp_scale = 1.0
        self.hand: Callable[[float], tuple[np.ndarray, np.ndarray] | None] | None = None
        """People moving the limp joints (kinesthetic teaching; :class:`hilrt_dynamixel.hand.HandPlayback`):
        wall time -> (q (12,), qd (12,)) or None. Only joints with Torque Enable 0 follow it (robot's hook)."""
        self.ff_mode = "rate" if opts.servo_feedforward == "command" else "none"
        """The servo law's ff: "rate" (the goals' rate, :func:`goal_rate`) or "none" (a P servo), from
        ``backend.physics.servo_feedforward``."""
        self.lock = threading.RLock()
        """Held while stepping and while the control channel changes the scene."""
        self.steps = 0
        self.slips = 0
        self.slip_log: deque[tuple[float, int]] = deque(maxlen=1000)
        """(wall time, steps let slip) of the last slips."""
        self.step_time: deque[float] = deque(maxlen=5000)
        self.trail: deque[tuple[Any, ...]] = deque(maxlen=int(60 * opts.trail_hz))
        """(t, x, y, z, touching the robot, 12 joints, 12 Goal Positions, lag behind the wall clock) every
        ``trail_hz``: the truth."""
        self._trail_every = max(1, round(self.hz / opts.trail_hz))
        first = pick_sequence(self.stand, experiment.robot)[0]
        w.reset_arms({"left": first.left, "right": first.right})  # parked with the cradles open (see brake)
        self._read_joints()
        q0 = self.q.copy() if self.q is not None else np.zeros(n)
        self.goal[:] = q0
        self.buses: dict[str, ServoBusEmulator] = {}
        for k, side in enumerate(SIDES):

            def factory(servo_id: int, info: ct.ModelInfo, q0: float, k: int = k) -> JointModel:
                return JointModel(self, 6 * k + list(ids).index(servo_id), info)

            self.buses[side] = ServoBusEmulator(
                ids,
                positions=q0[6 * k : 6 * k + 6],
                return_delay=return_delay,
                baud=baud,
                model_factory=factory,
            )
        base = Path("/dev/shm") if Path("/dev/shm").is_dir() else Path(os.environ.get("TMPDIR", "/tmp"))
        tag = f"hilrt-twin-{os.getpid()}-{id(self):x}"
        self.state = SceneState(state_path or base / f"{tag}.state", create=True)
        self.control_path = control_path or str(base / f"{tag}.sock")
        self.place_ball(None)
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []
        self._server: socket.socket | None = None
        self.t0 = time.monotonic()

    # -- lifecycle ------------------------------------------------------------------------------------------
    def start(self) -> PhysicsTwin:
        for emu in self.buses.values():
            emu.start()
        self._server = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        with contextlib.suppress(FileNotFoundError):
            os.unlink(self.control_path)
        self._server.bind(self.control_path)
        self._server.listen(4)
        self._server.settimeout(0.2)
        for fn, name in ((self._physics_loop, "twin-physics"), (self._serve, "twin-control")):
            th = threading.Thread(target=fn, name=name, daemon=True)
            th.start()
            self._threads.append(th)
        return self

    def stop(self) -> None:
        self._stop.set()
        for th in self._threads:
            th.join(timeout=2.0)
        self._threads.clear()
        for emu in self.buses.values():
            emu.stop()
        if self._server is not None:
            self._server.close()
            self._server = None
            with contextlib.suppress(FileNotFoundError):
                os.unlink(self.control_path)
        self.state.close()
        with contextlib.suppress(FileNotFoundError):
            os.unlink(self.state.path)
        self.world.close()

    def __enter__(self) -> PhysicsTwin:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    @property
    def paths(self) -> dict[str, str]:
        return {
            **{s: e.path for s, e in self.buses.items()},
            "state": str(self.state.path),
            "control": self.control_path,
        }

    # -- physics ---------------------------------------------------------------------------------------------
    def _read_joints(self) -> None:
        import pybullet as p

        w = self.world
        pos, vel, _, tau = zip(*p.getJointStates(w.robot, w.all_joints, physicsClientId=w.cid), strict=True)
        q = np.asarray(pos)
        self.qd = np.asarray(vel)
        self.tau = np.asarray(tau)
        self.q = q  # one reference swap: a bus thread sees an old or a new array, never a half-written one

    def _physics_loop(self) -> None:
        max_catchup = max(1, round(0.02 * self.hz))  # after a host stall, at most 20 ms of steps in a burst
        self.t0 = time.monotonic()
        steps = 0
        while not self._stop.is_set():
            now = time.monotonic()
            due = int((now - self.t0) * self.hz) - steps
            if due <= 0:
                time.sleep(max(0.0, self.t0 + (steps + 1) / self.hz - now))
                continue
            if due > max_catchup:  # let the twin's time slip rather than burst through a stall
                self.slips += due - max_catchup
                self.slip_log.append((now, due - max_catchup))
                self.t0 += (due - max_catchup) / self.hz
                due = max_catchup
            for _ in range(due):
                steps += 1
                self.step(self.t0 + steps / self.hz)

    def step(self, t: float) -> None:
        """One physics step ending at wall time ``t``: servo law, ``stepSimulation``, state out."""
        import pybullet as p

        w = self.world
        c0 = time.perf_counter()
        with self.lock:
            q = self.q if self.q is not None else np.zeros(12)
            ff = np.where(t - self.goal_t <= FF_WINDOW, self.ff, 0.0)
            v = np.clip(ff + self.kp * self.kp_scale * (self.goal - q), -self.v_max, self.v_max)
            self.brake &= ~self.torque
            forces = np.where(self.torque | self.brake, self.effort, 0.0)
            if self.hand is not None and (held := self.hand(t)) is not None:
                # People move the limp joints toward where the hand trajectory is, as strong as the joint.
                limp = ~self.torque
                hv = np.clip(held[1] + HAND_KP * (held[0] - q), -self.v_joint, self.v_joint)
                v = np.where(limp, hv, v)
                forces = np.where(limp, self.effort, forces)
            p.setJointMotorControlArray(
                w.robot,
                w.all_joints,
                p.VELOCITY_CONTROL,
                targetVelocities=v.tolist(),
                forces=forces.tolist(),
                physicsClientId=w.cid,
            )
            p.stepSimulation(physicsClientId=w.cid)
            self.steps += 1
            self._read_joints()
            pos, orn = p.getBasePositionAndOrientation(w.ball, physicsClientId=w.cid)
            self.state.write(t, self.q.tolist(), (*pos, *orn))
            if self.steps % self._trail_every == 0:
                touching = len(p.getContactPoints(bodyA=w.ball, bodyB=w.robot, physicsClientId=w.cid)) > 0
                lag = time.monotonic() - t  # how far the physics runs behind the wall clock (a host stall)
                self.trail.append(
                    (
                        t,
                        *pos,
                        touching,
                        tuple(self.q.tolist()),
                        tuple(self.goal.tolist()),
                        lag,
                        tuple(ff.tolist()),
                    )
                )
        self.step_time.append(time.perf_counter() - c0)

    # -- the world around the robot ---------------------------------------------------------------------------
    def place_ball(self, xyz: Sequence[float] | None, offset: Sequence[float] | None = None) -> list[float]:
        """Put the ball at ``xyz`` (default: on its stand, plus ``offset``), at rest. Returns where."""
        import pybullet as p

        at = np.asarray(self.stand if xyz is None else xyz, dtype=float)
        if offset is not None:
            at = at + np.asarray(offset, dtype=float)
        if xyz is None:
            self.stand_collides(True)
        with self.lock:
            w = self.world
            # Drop the ball's cached contacts first (see World.restore): a ball teleported out of a contact.
            w.park_ball()
            p.performCollisionDetection(physicsClientId=w.cid)
            w.place_ball(at)
        return at.tolist()

    def seat_ball(
        self, max_offset: float = 0.05, offset: Sequence[float] | None = None
    ) -> list[float] | None:
        """Put the ball at the midpoint of the two grippers' hold points (plus ``offset``), at rest: where the
        simulation spawns it. The backend uses it only for the ``ball_offset`` perturbation (the pick seats the
        ball itself, docs/twin.md); a ball further than ``max_offset`` from the seat is not moved (returns None).
        """
        import pybullet as p

        with self.lock:
            mid = 0.5 * (self.world.hold_point("left") + self.world.hold_point("right"))
            ball = np.asarray(
                p.getBasePositionAndOrientation(self.world.ball, physicsClientId=self.world.cid)[0]
            )
        if np.linalg.norm(ball - mid) > max_offset:
            return None  # a dropped ball stays dropped: the pick failed
        return self.place_ball(mid, offset)

    def scale_contacts(self, stiffness: float, damping: float, friction: float) -> None:
        """The ball's contact stiffness, damping and friction × these factors (1, 1, 1: as configured)."""
        import pybullet as p

        o = self.options
        with self.lock:
            p.changeDynamics(
                self.world.ball,
                -1,
                contactStiffness=o.contact_stiffness * stiffness,
                contactDamping=o.contact_damping * damping,
                lateralFriction=o.ball_friction * friction,
                physicsClientId=self.world.cid,
            )

    def stand_collides(self, on: bool) -> None:
        """Stand collision on or off. The twin's stand collides only while the ball is picked from it: the
        throw's start poses hold the ball where the stand is (the arms cannot reach lower), so after the lift the
        stand is a ghost until the ball is put back (on the robot the stand must be moved out of the way)."""
        import pybullet as p

        with self.lock:
            p.setCollisionFilterGroupMask(
                self.stand_body, -1, int(on), int(on), physicsClientId=self.world.cid
            )

    def set_hand(self, msg: dict[str, Any]) -> dict[str, Any]:
        """The ``hand`` control op: ``{"t": [n], "q": [[12] × n], "delay": s}`` sets the people's motion (not
        started), ``{"start": wall_t}`` starts it, ``{"clear": true}`` lets go. Returns ``{"hand": state}``."""
        from hilrt_dynamixel.hand import HandPlayback

        with self.lock:
            if msg.get("clear"):
                self.hand = None
            if "q" in msg:
                t, q = np.asarray(msg["t"], float), np.asarray(msg["q"], float)
                if t.ndim != 1 or q.shape != (t.size, 12) or t.size < 2 or np.any(np.diff(t) <= 0):
                    raise ValueError(
                        f"hand: t (n,) increasing and q (n, 12) expected, got {t.shape} {q.shape}"
                    )
                self.hand = HandPlayback(t, q, float(msg.get("delay", 1.0)))
            if "start" in msg:
                if not hasattr(self.hand, "start"):
                    raise ValueError("hand: no hand motion set to start")
                self.hand.start(float(msg["start"]))  # type: ignore[union-attr]
            state = (
                "none" if self.hand is None else ("set" if getattr(self.hand, "t0", 1) is None else "moving")
            )
        return {"hand": state}

    def truth(self, since: float = 0.0) -> dict[str, list[Any]]:
        """The ball's simulated trail since wall time ``since``: t, xyz, touching the robot; the 12 joints'
        positions, Goal Positions and feed-forward rates (left 1-6, right 1-6, rad, rad/s) and how far the
        physics ran behind the wall clock (s) at each sample; the physics slips since then ([wall time, steps])."""
        with self.lock:
            rows = [r for r in self.trail if r[0] >= since]
            slips = [list(e) for e in self.slip_log if e[0] >= since]
        return {
            "t": [r[0] for r in rows],
            "xyz": [list(r[1:4]) for r in rows],
            "contact": [bool(r[4]) for r in rows],
            "q": [list(r[5]) for r in rows],
            "goal": [list(r[6]) for r in rows],
            "lag": [r[7] for r in rows],
            "ff": [list(r[8]) for r in rows],
            "slips": slips,
        }

    def bus_counters(self) -> dict[str, int]:
        return {
            f"{s}_{k}": int(getattr(e, k))
            for s, e in self.buses.items()
            for k in ("packets", "replies", "crc_errors")
        }

    def hold_points(self) -> dict[str, list[float]]:
        """Where each gripper holds the ball's centre now (simulated joints), robot frame."""
        with self.lock:
            return {s: self.world.hold_point(s).tolist() for s in SIDES}

    def status(self) -> dict[str, Any]:
        st = np.asarray(self.step_time)
        return {
            "t": time.monotonic(),
            "steps": self.steps,
            "slips": self.slips,
            "step_ms_p50": float(np.median(st) * 1e3) if st.size else None,
            "q": self.q.tolist() if self.q is not None else None,
            "torque": self.torque.tolist(),
            "stand": self.stand.tolist(),
            "hold_points": self.hold_points(),
            "kp_scale": self.kp_scale,
            "reply_delay": {s: e.reply_delay for s, e in self.buses.items()},
        }

    def handle(self, msg: dict[str, Any]) -> dict[str, Any]:
        """One control request (see :class:`TwinControl` for the client)."""
        op = msg.get("op")
        if op == "status":
            return {"ok": True, **self.status()}
        if op == "place_ball":
            return {"ok": True, "xyz": self.place_ball(msg.get("xyz"), msg.get("offset"))}
        if op == "seat":
            xyz = self.seat_ball(float(msg.get("max_offset", 0.05)), msg.get("offset"))
            if xyz is None:
                return {"ok": False, "error": "the ball is not in the cradles (dropped)"}
            return {"ok": True, "xyz": xyz}
        if op == "stand":
            self.stand_collides(bool(msg.get("collide", True)))
            return {"ok": True}
        if op == "truth":
            return {"ok": True, **self.truth(float(msg.get("since", 0.0)))}
        if op == "hand":
            return {"ok": True, **self.set_hand(msg)}
        if op == "perturb":
            if "kp_scale" in msg:
                self.kp_scale = float(msg["kp_scale"])
            if "reply_delay" in msg:
                for e in self.buses.values():
                    e.reply_delay = float(msg["reply_delay"])
            if "contact" in msg:
                self.scale_contacts(*[float(v) for v in msg["contact"]])
            return {"ok": True}
        return {"ok": False, "error": f"unknown op {op!r}"}

    def _serve(self) -> None:
        assert self._server is not None
        while not self._stop.is_set():
            try:
                conn, _ = self._server.accept()
            except (TimeoutError, OSError):
                continue
            threading.Thread(target=self._client, args=(conn,), daemon=True).start()

    def _client(self, conn: socket.socket) -> None:
        with conn, conn.makefile("rwb") as f:
            for line in f:
                try:
                    reply = self.handle(json.loads(line))
                except Exception as exc:  # a bad request gets an answer, never kills the twin
                    reply = {"ok": False, "error": f"{type(exc).__name__}: {exc}"}
                f.write(json.dumps(reply).encode() + b"\n")
                f.flush()


class TwinControl:
    """Client of a :class:`PhysicsTwin`'s control socket (blocking; each call is one short round trip)."""

    def __init__(self, path: str, timeout: float = 5.0) -> None:
        self.path = path
        self._sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        self._sock.settimeout(timeout)
        self._sock.connect(path)
        self._f = self._sock.makefile("rwb")
        self._lock = threading.Lock()

    def call(self, op: str, **kw: Any) -> dict[str, Any]:
        with self._lock:
            self._f.write(json.dumps({"op": op, **kw}).encode() + b"\n")
            self._f.flush()
            line = self._f.readline()
        if not line:
            raise ConnectionError(f"twin control {self.path}: the twin closed the connection")
        reply = json.loads(line)
        if not reply.get("ok"):
            raise RuntimeError(f"twin control {op}: {reply.get('error')}")
        return reply

    def close(self) -> None:
        # The twin may be gone already (it ended, or crashed): flushing our end of its socket then fails with
        # a broken pipe, which is what closing expects; nothing else is dropped.
        with contextlib.suppress(OSError):
            self._f.close()
        with contextlib.suppress(OSError):
            self._sock.close()


# --------------------------------------------------------------------------------------- the process
def link(path: str, target: str) -> None:
    """Symlink ``path`` → ``target`` (replacing an old link; refusing to replace anything else)."""
    p = Path(path)
    if p.is_symlink():
        p.unlink()
    elif p.exists():
        raise FileExistsError(f"--link {path}: exists and is not a symlink")
    p.symlink_to(target)


def main(argv: list[str] | None = None, experiment: ExperimentConfig | None = None) -> int:
    """``python -m hilrt_dynamixel.physics --experiment FILE [--link L --link R] [--gui]``: the twin in its own
    process. Prints one JSON line with the device paths, state file and control socket, then runs until
    SIGTERM, Ctrl-C, ``--duration`` or (``--watch-stdin``) stdin closing; then one JSON line of counters."""
    import argparse
    import signal

    ap = argparse.ArgumentParser(description="Dynamixel PRO emulator in physics mode (PyBullet twin)")
    ap.add_argument("--experiment", required=True, help="experiment JSON (ExperimentConfig) or YAML")
    ap.add_argument("--link", action="append", default=[], help="symlink for the left, then the right bus")
    ap.add_argument("--gui", action="store_true")
    ap.add_argument("--return-delay", type=int, default=250)
    ap.add_argument("--baud", type=int, default=3_000_000)
    ap.add_argument("--state", default=None)
    ap.add_argument("--control", default=None)
    ap.add_argument("--duration", type=float, default=None, help="stop after this many seconds")
    ap.add_argument("--watch-stdin", action="store_true", help="stop when stdin closes (a parent process)")
    args = ap.parse_args(argv)
    cfg = experiment if experiment is not None else load_experiment(args.experiment)
    o = twin_section(cfg)
    done = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: done.set())
    twin = PhysicsTwin(
        cfg,
        physics=o.get("physics"),
        stand=o.get("stand"),
        ids=o.get("ids", (1, 2, 3, 4, 5, 6)),
        return_delay=args.return_delay,
        baud=args.baud,
        gui=args.gui or bool(o.get("gui", False)),
        state_path=args.state,
        control_path=args.control,
    )
    with twin:
        for side, path in zip(SIDES, args.link, strict=False):
            link(path, twin.buses[side].path)
        print(json.dumps(twin.paths), flush=True)
        if args.watch_stdin:
            threading.Thread(target=lambda: (sys.stdin.read(), done.set()), daemon=True).start()
        with contextlib.suppress(KeyboardInterrupt):
            done.wait(args.duration)
        with contextlib.suppress(OSError):  # the parent may have gone already
            print(json.dumps({"steps": twin.steps, "slips": twin.slips, **twin.bus_counters()}), flush=True)
        for path in args.link:
            with contextlib.suppress(OSError):
                if Path(path).is_symlink():
                    Path(path).unlink()
    return 0


def load_experiment(path: str) -> ExperimentConfig:
    """An experiment from a JSON dump (what the backend hands its twin process) or a YAML file."""
    if path.endswith(".json"):
        return ExperimentConfig.model_validate(json.loads(Path(path).read_text()))
    from hilrt.config import load_config

    return load_config(path)


def twin_section(cfg: ExperimentConfig) -> dict[str, Any]:
    """The twin's options from a dynamixel backend section (``physics``, ``stand``, ``ids``, ``gui``)."""
    if cfg.backend.name != "dynamixel":
        return {}
    o = cfg.backend.options
    return {k: o[k] for k in ("physics", "stand", "ids", "gui") if k in o and o[k] is not None}


if __name__ == "__main__":
    raise SystemExit(main())
