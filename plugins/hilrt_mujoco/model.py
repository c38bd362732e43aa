"""The MuJoCo model of the scene: the robot of ``hilrt robot urdf``, the floor, the hoop ring and the ball.

Built with MuJoCo's own URDF importer from :func:`hilrt.motion.urdf.urdf_from_config` (the same text PyBullet
loads), then completed through ``mujoco.MjSpec``:

- **Inertias**: the URDF's (the spec's values about each link's COM); the fixed mounts, flanges and grippers
  are fused into their links (``fusestatic``), as PyBullet's ``URDF_MERGE_FIXED_LINKS`` does.
- **Contact exclusions**: MuJoCo lets every pair of bodies collide except parent and child; the arms' boxes
  overlap at the joints and the two grippers may touch, so the robot's geoms only collide with the ball
  (``contype``/``conaffinity`` bits), and the floor and hoop only with the ball too.
- **Servos**: one ``velocity`` actuator per joint (torque ``kv·(v_cmd − v)`` clipped to the joint's effort),
  the integrator ``implicitfast`` (implicit in the actuator's damping: stable at a 2 ms step).
- **Soft ball**: ``solref = (−k/m, −d/m)`` on the ball's geom makes each contact a spring-damper of stiffness
  ``k`` N/m and damping ``d`` N·s/m for the ball's mass ``m`` (MuJoCo's direct reference-acceleration form),
  ``solimp`` with a flat impedance 0.99 so the spring, not the impedance, sets the force; friction μ (MuJoCo
  takes the larger of the two geoms' values: 1 × 1 here, PyBullet's product is 1 too), a little rolling
  friction so the ball comes to rest.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from hilrt.config import ExperimentConfig
from hilrt.motion import robot_model as rm
from hilrt.motion.urdf import urdf_from_config
from hilrt.types import SIDES
from hilrt_mujoco.options import MuJoCoOptions

HOOP_SEGMENTS = 24
IMPEDANCE = 0.7
CONDIM = 6

"""MuJoCo's constraint impedance d for the ball's contacts (see :func:`build_model`)."""
ROBOT, BALL, SCENE = 1, 2, 4
"""Collision bits: robot geoms collide with the ball only; floor and hoop with the ball only."""


def _compiler_tag(text: str) -> str:
    tag = '<mujoco><compiler discardvisual="true" fusestatic="true" strippath="false"/></mujoco>\n'
    head, rest = text.split("<robot ", 1)
    name, body = rest.split(">", 1)
    return f"{head}<robot {name}>\n  {tag}{body}"


def build_model(experiment: ExperimentConfig, options: MuJoCoOptions) -> mujoco.MjModel:
    """The compiled model (see the module docstring)."""
    o = options
    spec = mujoco.MjSpec.from_string(_compiler_tag(urdf_from_config(experiment.robot)))
    spec.option.timestep = 1.0 / o.physics_hz
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.iterations = o.solver_iterations
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    # A soft normal (IMPEDANCE) also makes friction soft (the ball would creep out of the cradle at F/D);
    # noslip iterations make friction hard again, as Bullet's friction anchors do.
    spec.option.noslip_iterations = o.noslip_iterations
    for g in spec.geoms:
        g.contype, g.conaffinity = ROBOT, BALL
        g.friction = [o.rod_friction, 0.0, 0.0]
    for side in SIDES:
        for spec_j in rm.JOINT_SPECS:
            a = spec.add_actuator()
            a.name = f"{side}_{spec_j.name}"
            a.target = f"{side}_{spec_j.name}"
            a.trntype = mujoco.mjtTrn.mjTRN_JOINT
            a.set_to_velocity(kv=o.servo_kv)
            a.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
            a.forcerange = [-spec_j.effort, spec_j.effort]
    world = spec.worldbody
    floor = world.add_geom()
    floor.name = "floor"
    floor.type = mujoco.mjtGeom.mjGEOM_PLANE
    floor.size = [10.0, 10.0, 0.1]
    floor.contype, floor.conaffinity = SCENE, BALL
    floor.friction = [o.floor_friction, 0.0, 0.0]
    hoop = experiment.task.hoop
    rc = hoop.radius + hoop.rim_thickness
    half = rc * math.sin(math.pi / HOOP_SEGMENTS)
    for k in range(HOOP_SEGMENTS):
        a = 2 * math.pi * (k + 0.5) / HOOP_SEGMENTS
        g = world.add_geom()
        g.name = f"rim{k}"
        g.type = mujoco.mjtGeom.mjGEOM_CAPSULE
        g.size = [hoop.rim_thickness, half, 0.0]
        g.pos = [hoop.center[0] + rc * math.cos(a), hoop.center[1] + rc * math.sin(a), hoop.center[2]]
        # The capsule's axis (z) along the ring's tangent (-sin a, cos a, 0).
        q = np.zeros(4)
        mujoco.mju_euler2Quat(q, np.array([math.pi / 2, 0.0, a]), "xyz")
        g.quat = q
        g.contype, g.conaffinity = SCENE, BALL
    if hoop.backboard:
        cx, cy, cz = hoop.center
        g = world.add_geom()
        g.name = "backboard"
        g.type = mujoco.mjtGeom.mjGEOM_BOX
        g.size = [0.01, 0.9, 0.525]
        g.pos = [cx + hoop.radius + 2 * hoop.rim_thickness + 0.15, cy, cz + 0.3]
        g.contype, g.conaffinity = SCENE, BALL
    b = experiment.task.ball
    body = world.add_body()
    body.name = "ball"
    body.pos = [0.0, 0.0, -5.0]
    body.add_freejoint()
    g = body.add_geom()
    g.name = "ball"
    g.type = mujoco.mjtGeom.mjGEOM_SPHERE
    g.size = [b.radius, 0.0, 0.0]
    g.mass = b.mass
    g.contype, g.conaffinity = BALL, ROBOT | SCENE
    g.condim = CONDIM
    g.friction = [o.ball_friction, o.rolling_friction, o.rolling_friction]
    # MuJoCo's soft contact: acceleration = (1 − d)·a_free − d·(k·r + b·v) for penetration r; with
    # k = K/(m d), b = D/(m d) the contact is the spring K, damper D of the spec (static sag (1 − d)·mg/K).
    d = IMPEDANCE
    g.solref = [-o.contact_stiffness / (b.mass * d), -o.contact_damping / (b.mass * d)]
    g.solimp = [d, d, 0.001, 0.5, 2.0]
    g.priority = 1  # the ball's contact parameters win in every pair it is part of
    return spec.compile()
