"""The emulator's physics mode (the digital twin): servos that are PyBullet joints, on the wall clock.

Each test drives the twin through the real driver over its ptys. Wall clock and physics: few and marked.
"""

from __future__ import annotations

import asyncio
import time

import numpy as np
import pytest

from hilrt.config import ExperimentConfig
from hilrt.motion import pick
from hilrt.runtime import WallClock
from hilrt.types import SIDES
from hilrt_dynamixel.arm import DynamixelArm
from hilrt_dynamixel.driver import DynamixelBus
from hilrt_dynamixel.physics import PhysicsTwin, SceneState, TwinControl

pytestmark = [pytest.mark.physics, pytest.mark.realtime]


async def _arms(twin: PhysicsTwin, clock: WallClock) -> dict[str, DynamixelArm]:
    arms = {}
    for s in SIDES:
        bus = DynamixelBus(twin.buses[s].path, 3_000_000, timeout=0.05, retries=1)
        arms[s] = DynamixelArm(s, bus, [1, 2, 3, 4, 5, 6], clock, 0)
        await arms[s].connect()
    return arms


def test_pick_sequence_is_pure_planning_from_the_stand() -> None:
    cfg = ExperimentConfig(name="x")
    stand = pick.default_stand(cfg)
    seq = pick.pick_sequence(stand, cfg.robot, start=np.zeros(6))
    by = {p.name: p for p in seq}
    # The grasp (last close) puts the two hold points' midpoint on the ball; the lift raises it by LIFT.
    assert np.allclose(pick.hold_midpoint(seq[-2].left, cfg.robot), stand, atol=1e-4)
    assert np.allclose(
        pick.hold_midpoint(by["lift"].left, cfg.robot), stand + np.array([0, 0, pick.LIFT]), atol=1e-4
    )
    # Open poses keep each cradle OPEN m out to its side; the arms are mirror images throughout.
    from hilrt.motion import kinematics as kin

    for p in seq:
        assert np.allclose(p.right, p.left * np.array([-1, 1, 1, -1, 1, -1]), atol=1e-6)
    f_open = kin.fk(by["open"].left, side="left", robot_cfg=cfg.robot)[:3, 3]
    f_grasp = kin.fk(seq[-2].left, side="left", robot_cfg=cfg.robot)[:3, 3]
    assert np.allclose(f_open - f_grasp, [0, pick.OPEN, 0], atol=1e-4)
    # A stand out of reach is refused with a message, not a wrong pose.
    with pytest.raises(ValueError, match="out of the arms' reach"):
        pick.grasp_pose(stand + np.array([2.0, 0, 0]), cfg.robot)


def test_torque_off_makes_the_arm_limp_and_torque_on_holds() -> None:
    cfg = ExperimentConfig(name="x")
    with PhysicsTwin(cfg) as twin:

        async def main() -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
            clock = WallClock()
            arms = await _arms(twin, clock)
            for a in arms.values():
                await a.enable()
            pose = np.array([0.0, 0.3, 0.3, 0.0, 0.0, 0.0])
            from hilrt_dynamixel.twin import move_through

            await move_through(arms, clock, [{s: pose for s in SIDES}], 1.0, 0.004, 0.02, 3.0)
            before = {s: (await a.read()).position for s, a in arms.items()}
            await arms["left"].disable()  # broadcast Torque Enable 0 on the left bus only
            await asyncio.sleep(0.6)  # the right arm's servos keep their goal (torque on)
            after = {s: (await a.read()).position for s, a in arms.items()}
            return before["left"], after["left"], before["right"], after["right"]

        bl, al, br, ar = asyncio.run(main())
    # Limp: the shoulder lift falls under gravity (the upper arm leans forward, q2 grows) by far more than the
    # held arm moves in the same time.
    assert al[1] - bl[1] > 0.3
    assert np.max(np.abs(ar - br)) < 0.03


def test_scene_state_and_control_channel() -> None:
    cfg = ExperimentConfig(name="x")
    with PhysicsTwin(cfg) as twin:
        ctl = TwinControl(twin.control_path)
        state = SceneState(twin.state.path)
        time.sleep(0.1)
        t, q, ball = state.read()
        assert abs(t - time.monotonic()) < 0.5 and q.shape == (12,)
        assert np.allclose(ball[:3], twin.stand, atol=2e-3)  # resting on the stand's pins
        moved = ctl.call("place_ball", xyz=[1.0, 0.5, 2.0])["xyz"]
        time.sleep(0.1)
        truth = ctl.call("truth", since=time.monotonic() - 0.05)
        assert moved == [1.0, 0.5, 2.0] and truth["xyz"][-1][2] < 2.0  # falling
        with pytest.raises(RuntimeError, match="unknown op"):
            ctl.call("teleport")
        ctl.close()
        state.close()
