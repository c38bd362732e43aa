"""The twin's servo law pieces that need no wall clock: the goals' rate (feed-forward) and the camera's flight
window. Pure functions, milliseconds each."""

from __future__ import annotations

import numpy as np

from hilrt.config import RuntimeConfig
from hilrt_dynamixel.physics import FF_WINDOW, JointModel, goal_rate
from hilrt_dynamixel.twin_camera import in_flight


class _Twin:
    """What a JointModel writes into: the twin's per-joint arrays (one joint here)."""

    control_period = 0.004
    ff_mode = "rate"
    servo_kp = 100.0

    def __init__(self) -> None:
        self.goal = np.zeros(1)
        self.goal_t = np.zeros(1)
        self.ff = np.zeros(1)
        self.torque = np.zeros(1, dtype=bool)
        self.kp = np.zeros(1)
        self.v_max = np.zeros(1)


class _Info:
    pass


def _command(model: JointModel, t: float, goal: float) -> None:
    from hilrt_dynamixel.servo_model import ServoCommand

    model.command(t, ServoCommand(goal=goal, torque=True, velocity_cap=3.0))


def test_the_feed_forward_follows_the_commands_rate_despite_the_buss_jitter() -> None:
    # A joint commanded along q = sin(8 t) (rate up to 8 rad/s) once per 4 ms tick: each goal is the plan at the
    # tick's wake-up (up to 0.6 ms late) and reaches the servo after the tick's sync read (1.2 ms plus a
    # long tail up to 10 ms), some ticks skipped (overruns). What the twin's bus sees.
    rng = np.random.default_rng(3)
    twin = _Twin()
    model = JointModel(twin, 0, _Info())  # type: ignore[arg-type]
    err, naive = [], []
    prev = None
    k = 0
    while k < 200:
        k += 1 + int(rng.random() < 0.03)
        wake = 0.004 * k + rng.exponential(0.0002)
        arrival = wake + 0.0012 + min(0.01, rng.lognormal(np.log(0.0005), 1.0))
        goal = float(np.sin(8 * wake))
        _command(model, arrival, goal)
        rate = 8 * np.cos(8 * arrival)  # what the simulation's servo would be told at that instant
        if prev is not None and k > 5:
            err.append(twin.ff[0] - rate)
            naive.append((goal - prev[1]) / (arrival - prev[0]) - rate)
        prev = (arrival, goal)
    rms = float(np.sqrt(np.mean(np.square(err))))
    rms_naive = float(np.sqrt(np.mean(np.square(naive))))
    # The slope over four writes: within a fifth of the rate's amplitude (its lag included); two writes'
    # difference is off by far more (two writes arriving together: spikes, which shook the ball out of the cradles).
    assert rms < 0.2 * 8 and rms < 0.1 * rms_naive, (rms, rms_naive)


def test_an_unchanged_goal_stops_the_feed_forward_and_a_pause_resets_it() -> None:
    twin = _Twin()
    model = JointModel(twin, 0, _Info())  # type: ignore[arg-type]
    for k in range(5):
        _command(model, 0.004 * k, 0.01 * k)  # 2.5 rad/s
    assert abs(twin.ff[0] - 2.5) < 1e-9
    for k in range(5, 9):
        _command(model, 0.004 * k, 0.04)  # the command stopped moving: four unchanged goals, rate 0
    assert abs(twin.ff[0]) < 1e-9
    _command(model, 0.032 + FF_WINDOW + 0.01, 0.5)  # a new motion after a pause: no rate from before it
    assert twin.ff[0] == 0.0


def test_goal_rate_is_the_least_squares_slope() -> None:
    assert goal_rate([0.0], [1.0]) == 0.0
    assert abs(goal_rate([0.0, 0.008], [0.0, 0.016]) - 2.0) < 1e-12
    assert abs(goal_rate([0.0, 0.005, 0.008, 0.012], [0.0, 0.01, 0.016, 0.024]) - 2.0) < 1e-9


def test_the_camera_renders_every_frame_only_while_the_ball_flies() -> None:
    seat = np.array([0.4, 0.0, 1.2])
    dt = 1 / 30

    # In the cradles (within the gap of the seat), even swinging fast: not in flight.
    def at(dx: float, dz: float = 0.0) -> np.ndarray:
        return seat + np.array([dx, 0.0, dz])

    assert not in_flight(at(0.02), seat, at(-0.1), dt, 0.05, 0.2)
    # On the stand or on the floor, at rest, far from the cradles: not in flight.
    assert not in_flight(np.array([0.5, 0.3, 0.9]), seat, np.array([0.5, 0.3, 0.9]), dt, 0.05, 0.2)
    # Out of the cradles and moving: in flight; no earlier sample: not yet.
    assert in_flight(at(0.2, 0.1), seat, at(0.1, 0.05), dt, 0.05, 0.2)
    assert not in_flight(at(0.2, 0.1), seat, None, dt, 0.05, 0.2)


def test_barrier_slack_reaches_the_waypoint_barrier() -> None:
    from hilrt.motion import robot_model as rm
    from hilrt.runtime.ideal_arm import IdealArm
    from hilrt.runtime.runtime import Runtime
    from hilrt.runtime.virtual_clock import VirtualClock
    from hilrt.types import WaypointPlan

    clock = VirtualClock(0.0)
    arms = {s: IdealArm(s, clock) for s in ("left", "right")}
    q = np.zeros((3, 6))
    q[1] += 0.1
    plan = WaypointPlan(
        t=np.array([0.0, 0.1, 0.2]),
        q={s: q.copy() for s in arms},
        qd={s: np.zeros((3, 6)) for s in arms},
        joint_names={s: rm.joint_names(s) for s in arms},
    )
    for slack in (1.5, 6.0):  # the default, and hil_hoop's
        rt = Runtime(arms, clock, RuntimeConfig(barrier_slack=slack))
        ex = rt._new_execution(plan, {s: np.zeros(6) for s in arms})
        assert abs(ex.barrier.slack - slack * 0.004) < 1e-12
