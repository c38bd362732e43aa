"""The simulated scene of the seed's §5.1: floor, the dual-arm robot, the hoop ring (and backboard), the ball.

:class:`World` owns one PyBullet client and the ids in it. It knows nothing of time or the runtime; the
backend steps it. Every call passes ``physicsClientId`` so several worlds can live in one process.
"""

from __future__ import annotations

import contextlib
import math
import os
import sys
import tempfile
from dataclasses import dataclass

import numpy as np
import pybullet as p

from hilrt.config import ExperimentConfig
from hilrt.motion import robot_model as rm
from hilrt.motion.urdf import urdf_from_config
from hilrt.silence import silenced
from hilrt.types import SIDES
from hilrt_pybullet.options import PyBulletOptions

HOOP_SEGMENTS = 24
"""Capsules in the ring: adjacent capsules overlap, so the rim is smooth to within 0.1 mm."""
RING_CHUNK = 12
"""Capsules per ring body (PyBullet keeps at most 16 shapes in one shape array)."""
BALL_COLOR = (1.0, 0.85, 0.05, 1.0)  # the seed's bright yellow ball (what the HSV tracker looks for)


def display_available() -> bool:
    """True when a GUI window can open (X11 or Wayland display set)."""
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")) or sys.platform in (
        "darwin",
        "win32",
    )


def ring_capsules(
    center: tuple[float, float, float], radius: float, tube: float, n: int = HOOP_SEGMENTS
) -> tuple[np.ndarray, np.ndarray, float]:
    """Capsules approximating a horizontal torus whose inner edge has ``radius``.

    Returns:
        positions: array, shape (n, 3), each capsule's centre (world frame).
        quaternions: array, shape (n, 4), xyzw, turning the capsule's z axis along the ring's tangent.
        length: the capsules' cylinder length, m (a chord between neighbouring centres).
    """
    rc = radius + tube
    a = 2 * np.pi * (np.arange(n) + 0.5) / n
    pos = np.stack([center[0] + rc * np.cos(a), center[1] + rc * np.sin(a), np.full(n, center[2])], axis=1)
    # Tangent at angle a is (-sin a, cos a, 0): rotate z onto it = rotate about the radial axis by 90°.
    quats = np.array([p.getQuaternionFromEuler((0.0, math.pi / 2, float(ai) + math.pi / 2)) for ai in a])
    return pos, quats, 2 * rc * math.sin(math.pi / n)


@dataclass
class ArmIndices:
    """PyBullet joint/link indices of one arm."""

    joints: list[int]
    end_link: int
    """The link carrying the flange and the gripper (merged into it at load)."""


def _connect(gui: bool) -> int:
    cid = p.connect(p.GUI if gui else p.DIRECT)
    if cid < 0:
        raise RuntimeError("could not connect to PyBullet")
    return cid


def _disconnect(cid: int) -> None:
    with contextlib.suppress(p.error):
        p.disconnect(physicsClientId=cid)


def _physics(cid: int, options: PyBulletOptions) -> None:
    p.resetSimulation(physicsClientId=cid)
    p.setGravity(0, 0, -9.81, physicsClientId=cid)
    p.setPhysicsEngineParameter(
        fixedTimeStep=1.0 / options.physics_hz,
        numSolverIterations=options.solver_iterations,
        numSubSteps=0,
        deterministicOverlappingPairs=1,
        physicsClientId=cid,
    )


def make_floor(cid: int, options: PyBulletOptions) -> int:
    """The floor: a plane at z = 0 (friction ``options.floor_friction``)."""
    col = p.createCollisionShape(p.GEOM_PLANE, physicsClientId=cid)
    vis = p.createVisualShape(
        p.GEOM_BOX, halfExtents=[8, 8, 0.001], rgbaColor=[0.42, 0.44, 0.47, 1], physicsClientId=cid
    )
    floor = p.createMultiBody(0, col, vis, basePosition=[0, 0, 0], physicsClientId=cid)
    p.changeDynamics(floor, -1, lateralFriction=options.floor_friction, physicsClientId=cid)
    return floor


@dataclass
class Hoop:
    """The hoop's bodies in one client."""

    parts: list[int]
    """The ring's bodies (RING_CHUNK capsules each)."""
    backboard: int | None
    backboard_x: float
    """x of the board's front face, m (inf without a board)."""


def make_hoop(cid: int, experiment: ExperimentConfig) -> Hoop:
    """The ring (and the optional backboard) of ``experiment.task.hoop``."""
    hoop = experiment.task.hoop
    tube = hoop.rim_thickness
    pos, quats, length = ring_capsules(hoop.center, hoop.radius, tube)
    # PyBullet keeps at most 16 shapes of a shape array (silently: a 24-capsule ring had gaps), so the ring
    # is made of bodies of RING_CHUNK capsules each.
    parts: list[int] = []
    for k in range(0, len(pos), RING_CHUNK):
        sl = slice(k, k + RING_CHUNK)
        m = len(pos[sl])
        shapes = dict(shapeTypes=[p.GEOM_CAPSULE] * m, radii=[tube] * m, lengths=[length] * m)
        col = p.createCollisionShapeArray(
            collisionFramePositions=pos[sl].tolist(),
            collisionFrameOrientations=quats[sl].tolist(),
            physicsClientId=cid,
            **shapes,
        )
        vis = p.createVisualShapeArray(
            visualFramePositions=pos[sl].tolist(),
            visualFrameOrientations=quats[sl].tolist(),
            physicsClientId=cid,
            **shapes,
        )  # no rgbaColors here: PyBullet 3.2.7 crashes on that list beyond a few shapes
        part = p.createMultiBody(0, col, vis, basePosition=[0, 0, 0], physicsClientId=cid)
        for i in range(m):  # colour every shape of the compound
            p.changeVisualShape(part, -1, shapeIndex=i, rgbaColor=[0.95, 0.35, 0.05, 1], physicsClientId=cid)
        parts.append(part)
    if not hoop.backboard:
        return Hoop(parts, None, float("inf"))
    cx, cy, cz = hoop.center
    half = [0.01, 0.9, 0.525]
    centre = [cx + hoop.radius + 2 * tube + 0.15, cy, cz + 0.3]
    bcol = p.createCollisionShape(p.GEOM_BOX, halfExtents=half, physicsClientId=cid)
    bvis = p.createVisualShape(p.GEOM_BOX, halfExtents=half, rgbaColor=[1, 1, 1, 1], physicsClientId=cid)
    board = p.createMultiBody(0, bcol, bvis, basePosition=centre, physicsClientId=cid)
    return Hoop(parts, board, centre[0] - half[0])


def make_ball(cid: int, experiment: ExperimentConfig, options: PyBulletOptions) -> int:
    """The soft ball, parked below the floor."""
    ball = experiment.task.ball
    col = p.createCollisionShape(p.GEOM_SPHERE, radius=ball.radius, physicsClientId=cid)
    vis = p.createVisualShape(p.GEOM_SPHERE, radius=ball.radius, rgbaColor=BALL_COLOR, physicsClientId=cid)
    body = p.createMultiBody(ball.mass, col, vis, basePosition=[0, 0, -5], physicsClientId=cid)
    o = options
    # Stiffness/damping on the ball make every contact it has soft (manipulator-h.md: set both; then
    # restitution no longer matters and the bounce comes from the damping ratio).
    p.changeDynamics(
        body,
        -1,
        contactStiffness=o.contact_stiffness,
        contactDamping=o.contact_damping,
        lateralFriction=o.ball_friction,
        rollingFriction=o.rolling_friction,
        spinningFriction=o.rolling_friction,
        frictionAnchor=int(o.friction_anchor),
        linearDamping=0.0,  # Bullet's default 0.04 is a drag the seed's ball does not have
        angularDamping=0.0,
        physicsClientId=cid,
    )
    return body


def set_ball_contact(cid: int, ball: int, stiffness: float, damping: float, friction: float) -> None:
    """Change the ball's soft contact (perturbations vary it per rollout)."""
    p.changeDynamics(
        ball,
        -1,
        contactStiffness=stiffness,
        contactDamping=damping,
        lateralFriction=friction,
        physicsClientId=cid,
    )


BallState = tuple[tuple[float, ...], tuple[float, ...], tuple[float, ...], tuple[float, ...]]
"""Position (3), orientation (4, xyzw), linear (3) and angular (3) velocity of the ball."""


def ball_state(cid: int, ball: int) -> BallState:
    pos, orn = p.getBasePositionAndOrientation(ball, physicsClientId=cid)
    lin, ang = p.getBaseVelocity(ball, physicsClientId=cid)
    return pos, orn, lin, ang


def set_ball_state(cid: int, ball: int, state: BallState) -> None:
    pos, orn, lin, ang = state
    p.resetBasePositionAndOrientation(ball, pos, orn, physicsClientId=cid)
    p.resetBaseVelocity(ball, lin, ang, physicsClientId=cid)


def drop_contacts(cid: int, ball: int) -> None:
    """Forget the ball's cached contacts (manifolds and their warm-start impulses).

    ``restoreState`` and a teleported ball keep Bullet's contact manifolds: a ball that ended the previous
    rollout in contact (held, on the rim, on the floor) would start the next one with that contact's cached
    points, so a rollout would depend on what ran before it. Moving the ball out of everything's reach and
    running collision detection drops them."""
    p.resetBasePositionAndOrientation(ball, [0, 0, -5], [0, 0, 0, 1], physicsClientId=cid)
    p.resetBaseVelocity(ball, [0, 0, 0], [0, 0, 0], physicsClientId=cid)
    p.performCollisionDetection(physicsClientId=cid)


class FlightWorld:
    """The scene without the robot (floor, hoop, ball) in a client of its own: where the ball flies once it
    has left the robot for good, so a step costs the ball's few contacts and not the 12-joint arms.

    Bullet solves separate islands independently, so the ball's flight here is the flight it has beside a
    resting robot in :class:`World`, step for step (a test checks the trails are bit-identical).
    """

    def __init__(self, experiment: ExperimentConfig, options: PyBulletOptions) -> None:
        self.cid = _connect(False)
        try:
            _physics(self.cid, options)
            self.floor = make_floor(self.cid, options)
            self.hoop = make_hoop(self.cid, experiment)
            self.ball = make_ball(self.cid, experiment, options)
        except BaseException:
            self.close()
            raise

    def take(self, state: BallState) -> None:
        """The ball, with no cached contacts, at ``state``."""
        drop_contacts(self.cid, self.ball)
        set_ball_state(self.cid, self.ball, state)
        p.changeDynamics(self.ball, -1, activationState=p.ACTIVATION_STATE_WAKE_UP, physicsClientId=self.cid)

    def close(self) -> None:
        if self.cid >= 0:
            _disconnect(self.cid)
            self.cid = -1


class World:
    """One PyBullet client with the robot, the hoop, the floor and the ball.

    A context manager (``with World(...) as w:``) that disconnects its client on exit; a failure while
    building disconnects it too.

    Args:
        experiment: robot mounting, hoop and ball come from here.
        options: contact, friction, physics rate and GUI.
    """

    def __init__(self, experiment: ExperimentConfig, options: PyBulletOptions) -> None:
        self.experiment = experiment
        self.options = options
        self.gui = False
        if options.gui:
            if display_available():
                self.gui = True
            else:
                print(
                    "hilrt_pybullet: gui requested but no display is available ($DISPLAY is not set); "
                    "running headless (use backend.video_path for a video instead)",
                    file=sys.stderr,
                )
        self.cid = _connect(self.gui)
        self.dt = 1.0 / options.physics_hz
        try:
            self._build()
        except BaseException:
            self.close()
            raise

    def _build(self) -> None:
        c, options = self.cid, self.options
        if self.gui:
            p.configureDebugVisualizer(p.COV_ENABLE_GUI, 0, physicsClientId=c)
            v = options.view
            d = np.subtract(v.eye, v.target)
            p.resetDebugVisualizerCamera(
                float(np.linalg.norm(d)),
                math.degrees(math.atan2(d[1], d[0])) + 90.0,
                -math.degrees(math.asin(d[2] / np.linalg.norm(d))),
                list(v.target),
                physicsClientId=c,
            )
        _physics(c, options)
        self.floor = make_floor(c, options)
        self.robot = self._load_robot()
        self.arm_indices = self._index_arms()
        hoop = make_hoop(c, self.experiment)
        self.hoop_parts = hoop.parts
        self.hoop = hoop.parts[0]
        self.backboard = hoop.backboard
        self.backboard_x = hoop.backboard_x
        """x of the board's front face, m."""
        self.ball = make_ball(c, self.experiment, options)
        self._configure_rods()
        self.floor_filtered = self._filter_floor()
        self.all_joints = [j for s in SIDES for j in self.arm_indices[s].joints]
        self.effort = np.concatenate([rm.EFFORT, rm.EFFORT])
        # Servos on, holding zero, before anything else happens.
        p.setJointMotorControlArray(
            self.robot,
            self.all_joints,
            p.VELOCITY_CONTROL,
            targetVelocities=[0.0] * 12,
            forces=self.effort.tolist(),
            physicsClientId=c,
        )
        self.park_ball()
        self.initial_state = p.saveState(physicsClientId=c)

    def __enter__(self) -> World:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- scene ---------------------------------------------------------------------------------------------
    def _load_robot(self) -> int:
        text = urdf_from_config(self.experiment.robot)
        fd, path = tempfile.mkstemp(suffix=".urdf", prefix="hilrt_robot_")
        try:
            with os.fdopen(fd, "w") as f:
                f.write(text)
            with silenced(sys.stdout):
                return p.loadURDF(
                    path,
                    useFixedBase=True,
                    # Merging the fixed links (mounts, flanges, grippers) into their parents makes a step ~35 %
                    # cheaper; the flange is then end_link's frame + FLANGE_OFFSET (see flange_pose).
                    flags=p.URDF_USE_INERTIA_FROM_FILE | p.URDF_MERGE_FIXED_LINKS,
                    physicsClientId=self.cid,
                )
        finally:
            os.unlink(path)

    def _index_arms(self) -> dict[str, ArmIndices]:
        by_joint: dict[str, int] = {}
        by_link: dict[str, int] = {}
        for i in range(p.getNumJoints(self.robot, physicsClientId=self.cid)):
            info = p.getJointInfo(self.robot, i, physicsClientId=self.cid)
            by_joint[info[1].decode()] = i
            by_link[info[12].decode()] = i
        return {
            s: ArmIndices(
                joints=[by_joint[n] for n in rm.joint_names(s)],
                end_link=by_link[f"{s}_end_link"],
            )
            for s in SIDES
        }

    def _configure_rods(self) -> None:
        o, c = self.options, self.cid
        for s in SIDES:
            p.changeDynamics(
                self.robot,
                self.arm_indices[s].end_link,
                lateralFriction=o.rod_friction,
                frictionAnchor=int(o.friction_anchor),
                physicsClientId=c,
            )

    def _filter_floor(self) -> bool:
        """Drop the robot-floor pairs when no link can reach the floor.

        The floor is a plane, whose bounding box is infinite: without this, Bullet's narrowphase tests every
        robot link against it on every step (≈ 10 % of an arms-only step). The pair can never touch when the
        lowest point any link can reach (its distance along the chain from the arm's base plus its own
        geometry, :func:`hilrt.motion.robot_model.reach_bound`) stays above the floor; then filtering it
        changes nothing but the cost (trails bit-identical, tested).
        """
        r = self.experiment.robot
        reach = rm.reach_bound()
        if rm.base_height(r.shoulder_height, r.base_height) - reach <= 0.0:
            return False
        c = self.cid
        for link in range(-1, p.getNumJoints(self.robot, physicsClientId=c)):
            p.setCollisionFilterPair(self.robot, self.floor, link, -1, 0, physicsClientId=c)
        return True

    def robot_box(self) -> tuple[np.ndarray, np.ndarray]:
        """Axis-aligned box around every robot link as it is now: lower and upper corner, each (3,)."""
        c = self.cid
        n = p.getNumJoints(self.robot, physicsClientId=c)
        boxes = np.array([p.getAABB(self.robot, k, physicsClientId=c) for k in range(-1, n)])
        return boxes[:, 0, :].min(axis=0), boxes[:, 1, :].max(axis=0)

    # -- state ---------------------------------------------------------------------------------------------
    def restore(self) -> None:
        """Back to the state saved after building, with no trace of the previous rollout (the ball's cached
        contacts are dropped first: :func:`drop_contacts`)."""
        drop_contacts(self.cid, self.ball)
        p.restoreState(stateId=self.initial_state, physicsClientId=self.cid)

    def park_ball(self) -> None:
        """Put the ball out of the way (below the floor, at rest)."""
        p.resetBasePositionAndOrientation(self.ball, [0, 0, -5], [0, 0, 0, 1], physicsClientId=self.cid)
        p.resetBaseVelocity(self.ball, [0, 0, 0], [0, 0, 0], physicsClientId=self.cid)

    def reset_arms(self, q: dict[str, np.ndarray]) -> None:
        """Joint positions set directly (no motion), velocities zero."""
        for s in SIDES:
            for j, v in zip(self.arm_indices[s].joints, q[s], strict=True):
                p.resetJointState(self.robot, j, float(v), 0.0, physicsClientId=self.cid)

    def flange_pose(self, side: str) -> tuple[np.ndarray, np.ndarray]:
        """Position (3,) and rotation matrix (3, 3) of a flange in the robot frame."""
        st = p.getLinkState(
            self.robot,
            self.arm_indices[side].end_link,
            computeForwardKinematics=True,
            physicsClientId=self.cid,
        )
        rot = np.array(p.getMatrixFromQuaternion(st[5])).reshape(3, 3)
        return np.array(st[4]) + rot @ np.array(rm.FLANGE_OFFSET), rot

    def hold_point(self, side: str) -> np.ndarray:
        """Where that gripper holds the ball's centre, robot frame, shape (3,)."""
        pos, rot = self.flange_pose(side)
        return pos + rot @ rm.gripper_hold_point(side)

    def place_ball(self, xyz: np.ndarray) -> None:
        p.resetBasePositionAndOrientation(
            self.ball, list(map(float, xyz)), [0, 0, 0, 1], physicsClientId=self.cid
        )
        p.resetBaseVelocity(self.ball, [0, 0, 0], [0, 0, 0], physicsClientId=self.cid)

    def close(self) -> None:
        if self.cid >= 0:
            _disconnect(self.cid)
            self.cid = -1
