"""The MuJoCo models of the scene: the robot of ``hilrt robot urdf``, the floor, the hoop ring and the ball
(:func:`build_model`), and the same scene without the robot for the ball's flight (:func:`build_flight_model`).

The robot comes through MuJoCo's own URDF importer from :func:`hilrt.motion.urdf.urdf_from_config` (the same
text PyBullet loads), then is completed through ``mujoco.MjSpec``:

- **Inertias**: the URDF's (the spec's values about each link's COM); the fixed mounts, flanges and grippers
  are fused into their links (``fusestatic``), as PyBullet's ``URDF_MERGE_FIXED_LINKS`` does.
- **Contact exclusions**: MuJoCo lets every pair of bodies collide except parent and child; the arms' boxes
  overlap at the joints and the two grippers may touch, so the robot's geoms only collide with the ball
  (``contype``/``conaffinity`` bits), and the floor and hoop only with the ball too.
- **Servos**: one ``velocity`` actuator per joint (torque ``kv·(v_cmd − v)`` clipped to the joint's effort),
  the integrator ``implicitfast``, each joint's ``kv`` from its inertia (:func:`servo_gains`).
- **Soft ball**: every contact of the ball is the implicit spring-damper of the options (K = 3000 N/m,
  D = 50 N·s/m), whatever it presses against (:func:`soft_contacts`); the rods carry Bullet's 1 mm collision
  margin (``rod_margin``); friction is Bullet's product of the two bodies' coefficients, nearly hard
  (``impratio``); the floor adds a little rolling friction so the ball comes to rest.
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
FLOOR_CONDIM = 6
"""Sliding, torsional and rolling friction between the ball and the floor (the ball comes to rest)."""
BULLET_FRICTION = 0.5
"""Bullet's friction of a body none is set for (the ring, the backboard): the pair's is the product."""
ROBOT, BALL, SCENE = 1, 2, 4
"""Collision bits: robot geoms collide with the ball only; floor and hoop with the ball only."""


def _compiler_tag(text: str) -> str:
    tag = '<mujoco><compiler discardvisual="true" fusestatic="true" strippath="false"/></mujoco>\n'
    head, rest = text.split("<robot ", 1)
    name, body = rest.split(">", 1)
    return f"{head}<robot {name}>\n  {tag}{body}"


def _options(spec: mujoco.MjSpec, o: MuJoCoOptions) -> None:
    spec.option.timestep = 1.0 / o.physics_hz
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.iterations = o.solver_iterations
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    spec.option.impratio = o.impratio
    spec.option.noslip_iterations = o.noslip_iterations


def _robot(spec: mujoco.MjSpec, o: MuJoCoOptions) -> None:
    for g in spec.geoms:
        g.contype, g.conaffinity = ROBOT, BALL
        if g.type == mujoco.mjtGeom.mjGEOM_CYLINDER:  # the gripper rods, as thick as Bullet makes them
            g.margin = o.rod_margin
        g.friction = [o.rod_friction * o.ball_friction, 0.0, 0.0]  # Bullet's product; no rolling on rods
    for side in SIDES:
        for spec_j in rm.JOINT_SPECS:
            a = spec.add_actuator()
            a.name = f"{side}_{spec_j.name}"
            a.target = f"{side}_{spec_j.name}"
            a.trntype = mujoco.mjtTrn.mjTRN_JOINT
            a.set_to_velocity(kv=1.0)  # per joint: servo_gains
            a.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
            a.forcerange = [-spec_j.effort, spec_j.effort]


def _scene(spec: mujoco.MjSpec, experiment: ExperimentConfig, o: MuJoCoOptions) -> None:
    """The floor, the hoop (ring of capsules, optional backboard) and the ball as a free body."""
    world = spec.worldbody
    floor = world.add_geom()
    floor.name = "floor"
    floor.type = mujoco.mjtGeom.mjGEOM_PLANE
    floor.size = [10.0, 10.0, 0.1]
    floor.contype, floor.conaffinity = SCENE, BALL
    floor.friction = [o.floor_friction * o.ball_friction, o.rolling_friction, o.rolling_friction]
    floor.condim = FLOOR_CONDIM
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
        g.friction = [BULLET_FRICTION * o.ball_friction, 0.0, 0.0]
    if hoop.backboard:
        cx, cy, cz = hoop.center
        g = world.add_geom()
        g.name = "backboard"
        g.type = mujoco.mjtGeom.mjGEOM_BOX
        g.size = [0.01, 0.9, 0.525]
        g.pos = [cx + hoop.radius + 2 * hoop.rim_thickness + 0.15, cy, cz + 0.3]
        g.contype, g.conaffinity = SCENE, BALL
        g.friction = [BULLET_FRICTION * o.ball_friction, 0.0, 0.0]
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
    g.friction = [o.ball_friction, o.rolling_friction, o.rolling_friction]


def build_model(experiment: ExperimentConfig, options: MuJoCoOptions) -> mujoco.MjModel:
    """The whole scene, robot included (see the module docstring)."""
    spec = mujoco.MjSpec.from_string(_compiler_tag(urdf_from_config(experiment.robot)))
    _options(spec, options)
    _robot(spec, options)
    _scene(spec, experiment, options)
    m = spec.compile()
    soft_contacts(m, options)
    servo_gains(m, options)
    return m


def build_flight_model(experiment: ExperimentConfig, options: MuJoCoOptions) -> mujoco.MjModel:
    """The scene without the robot: floor, hoop and ball with the same contacts as in :func:`build_model`
    (the ball's inverse weight is its own in both, so :func:`soft_contacts` gives the same parameters)."""
    spec = mujoco.MjSpec()
    _options(spec, options)
    _scene(spec, experiment, options)
    m = spec.compile()
    soft_contacts(m, options)
    return m


def soft_contacts(m: mujoco.MjModel, o: MuJoCoOptions) -> None:
    """Make every contact of the ball the implicit spring-damper ``contact_stiffness`` K, ``contact_damping`` D
    (what Bullet's ERP/CFM is), whatever the ball is pressed against: written into the compiled model per geom.

    MuJoCo solves ``(A + R) f = a_ref − a0`` over the active contacts, so ``f = (a_ref − J·a)/R``. The implicit
    spring ``f = K·p' + D·ṗ'`` (p' and ṗ' the penetration and its rate after the step h) is that law exactly
    when ``R = 1/(h (K h + D))``, ``a_ref = K R·p + ṗ/h`` (MuJoCo's ``a_ref = −B v − K·imp·dist`` with
    ``B = −solref₁/imp``, ``K = −solref₀/imp²``). MuJoCo sets ``R = (1 − imp)/imp · A₀`` with ``A₀`` the two
    bodies' inverse weights at ``qpos0`` (``body_invweight0``), so each geom gets the impedance that makes
    ``R`` that constant: the ball squeezed between two grippers then feels K (at one flat impedance 0.7 it
    felt K/(1 − imp), 3× stiffer: 16 N instead of 6 N at the 2 mm squeeze), and resting on the floor it sinks
    m·g/K (tested). Friction uses ``R/impratio`` (``impratio`` 100: nearly hard friction, as Bullet's; the
    held ball creeps < 1 mm/s, so no noslip iterations are needed). Every non-ball geom outranks the ball
    (priority), so its own parameters, condim and friction are the pair's.
    """
    h = float(m.opt.timestep)
    k, d = o.contact_stiffness, o.contact_damping
    r = 1.0 / (h * (k * h + d))
    ball = m.geom("ball").id
    ball_w = float(m.body_invweight0[m.geom_bodyid[ball], 0])
    for g in range(m.ngeom):
        if g == ball:
            continue
        a0 = ball_w + float(m.body_invweight0[m.geom_bodyid[g], 0])
        imp = a0 / (a0 + r)
        m.geom_priority[g] = 2
        m.geom_solimp[g] = (imp, imp, 0.001, 0.5, 2.0)
        m.geom_solref[g] = (-k * r * imp, -imp / h)  # MuJoCo divides these by imp² and imp


def servo_gains(m: mujoco.MjModel, o: MuJoCoOptions) -> None:
    """Each velocity servo's gain from its joint's inertia: ``kv = servo_response · M_jj / h``.

    Bullet's velocity motor is a constraint: within its torque limit it reaches the commanded velocity in one
    step, at any inertia. MuJoCo's velocity actuator is a damper ``kv (v_cmd − v)``, clipped to the torque limit
    on its explicit value while ``implicitfast`` integrates it implicitly: one gain for all joints (400 was
    used) is 130× a wrist's ``M_jj/h`` (6e-3 kg·m² at 2 ms), so the clip switches on at a velocity error of
    0.01 rad/s and the wrist chattered at ±1.7 rad/s per step (the cradle shook, the ball came loose). Near
    ``kv = M_jj/h`` the clipped torque is about the torque one step needs, so a saturated joint accelerates at
    its limit and an unsaturated one closes a fixed fraction of its velocity error every step. ``M_jj`` at
    ``qpos0``.
    """
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    full = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, full)
    h = float(m.opt.timestep)
    for a in range(m.nu):
        dof = m.jnt_dofadr[m.actuator_trnid[a, 0]]
        kv = o.servo_response * full[dof, dof] / h
        m.actuator_gainprm[a, 0] = kv
        m.actuator_biasprm[a, 2] = -kv
