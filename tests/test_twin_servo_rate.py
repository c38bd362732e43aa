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


def test_the_feed_forward_is_the_commands_rate_despite_the_buss_jitter() -> None:
    # A joint commanded along q = 2 t + 25 t² (rate 2 + 50 t) once per 4 ms tick, each write arriving late by
    # up to 1.8 ms (the host and the bus), one tick skipped (an overrun: the runtime skips missed deadlines).
    rng = np.random.default_rng(3)
    ticks = [k for k in range(40) if k != 20]
    twin = _Twin()
    model = JointModel(twin, 0, _Info())  # type: ignore[arg-type]
    errors, naive = [], []
    prev = None
    for k in ticks:
        t_cmd = 1.0 + 0.004 * k
        goal = 2 * (t_cmd - 1.0) + 25 * (t_cmd - 1.0) ** 2
        arrival = t_cmd + rng.uniform(0.0, 0.0018)
        _command(model, arrival, goal)
        true_rate = 2 + 50 * (t_cmd - 1.0)
        if k == 21:  # right after the skipped tick: the rate over the two ticks between the writes
            assert abs(twin.ff[0] - true_rate) < 0.25, twin.ff[0]
        if k > 22:
            errors.append(abs(twin.ff[0] - true_rate))
            naive.append(abs((goal - prev[1]) / (arrival - prev[0]) - true_rate))
        prev = (arrival, goal)
    # The rate on the control grid is exact for this parabola (second order); the rate over the arrival times
    # (what the twin used to fit) is off by tens of percent.
    assert max(errors) < 1e-9, max(errors)
    assert np.median(naive) > 0.1, np.median(naive)


def test_an_unchanged_goal_stops_the_feed_forward_at_once_and_a_pause_resets_it() -> None:
    twin = _Twin()
    model = JointModel(twin, 0, _Info())  # type: ignore[arg-type]
    for k in range(5):
        _command(model, 0.004 * k, 0.01 * k)  # 2.5 rad/s
    assert abs(twin.ff[0] - 2.5) < 1e-9
    _command(model, 0.020, 0.04)
    _command(model, 0.024, 0.04)  # the command stopped moving: two unchanged goals, rate 0
    assert abs(twin.ff[0]) < 1e-9
    _command(model, 0.024 + FF_WINDOW + 0.01, 0.5)  # a new motion after a pause: no rate from before it
    assert twin.ff[0] == 0.0


def test_goal_rate_falls_back_to_two_writes_over_the_ticks_between_them() -> None:
    assert goal_rate([(0, 1.0)], 0.004) == 0.0
    assert abs(goal_rate([(0, 0.0), (2, 0.016)], 0.004) - 2.0) < 1e-12  # a skipped tick
    assert abs(goal_rate([(0, 0.0), (1, 0.004), (3, 0.012)], 0.004) - 1.0) < 1e-12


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
