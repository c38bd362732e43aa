"""The dynamixel backend's digital twin: a :mod:`~hilrt_dynamixel.physics` process and the moves around a throw.

:class:`TwinProcess` starts ``python -m hilrt_dynamixel.physics`` (the emulator in physics mode) for an
experiment, reads the two pty paths, the scene-state file and the control socket it prints, and stops it
again. The backend then opens the ptys exactly as it opens ``/dev/ttyUSB0``: nothing on the robot's path
knows it is a twin.

:func:`move_through` drives both arms through joint-space key poses on the wall clock, one bus exchange per
control tick, with the cosine profile of :func:`hilrt.motion.pick.smooth_segment` (evaluated on elapsed time) (a held ball is never
jerked); the pick sequence and the move to the start pose use it.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
import os
import subprocess
import sys
import tempfile
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from hilrt.config import ExperimentConfig
from hilrt_dynamixel.physics import TwinControl

log = logging.getLogger("hilrt.dynamixel")


class TwinProcess:
    """The physics twin in its own process (no GIL shared with the control loop or the camera).

    Attributes:
        paths: ``left``/``right`` (pty devices), ``state`` (scene-state file), ``control`` (socket).
        control: a :class:`~hilrt_dynamixel.physics.TwinControl` on its socket.
    """

    def __init__(
        self, experiment: ExperimentConfig, gui: bool = False, return_delay: int = 250, baud: int = 3_000_000
    ) -> None:
        fd, self._cfg_path = tempfile.mkstemp(suffix=".json", prefix="hilrt-twin-")
        with os.fdopen(fd, "w") as f:
            f.write(experiment.model_dump_json())
        cmd = [
            sys.executable,
            "-m",
            "hilrt_dynamixel.physics",
            "--experiment",
            self._cfg_path,
            "--watch-stdin",
        ]
        cmd += ["--return-delay", str(return_delay), "--baud", str(baud)] + (["--gui"] if gui else [])
        self.proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
        assert self.proc.stdout is not None
        line = self.proc.stdout.readline().strip()
        try:
            self.paths: dict[str, str] = json.loads(line)
        except json.JSONDecodeError:
            self.close()
            raise RuntimeError(f"the twin's physics process did not start (printed {line!r})") from None
        self.control = TwinControl(self.paths["control"])

    def close(self) -> None:
        control = getattr(self, "control", None)  # None: the process never said where its control socket is
        if control is not None:
            control.close()
        if self.proc.poll() is None:
            assert self.proc.stdin is not None
            # The twin ends when its stdin closes. It may have died meanwhile (a broken pipe) or not end within
            # 5 s (TimeoutExpired): then it is terminated below.
            with contextlib.suppress(OSError, subprocess.TimeoutExpired):
                self.proc.stdin.close()
                self.proc.wait(timeout=5)
        if self.proc.poll() is None:
            self.proc.terminate()
            self.proc.wait(timeout=5)
        with contextlib.suppress(FileNotFoundError):
            os.unlink(self._cfg_path)


async def move_through(
    arms: Mapping[str, Any],
    clock: Any,
    poses: Sequence[Mapping[str, np.ndarray]],
    speed: float,
    period: float,
    tolerance: float,
    timeout: float,
    dwell: float = 0.0,
) -> dict[str, np.ndarray]:
    """Both arms through ``poses`` (each side → joints (6,)) on the wall clock, then wait until every joint is
    within ``tolerance`` of the last pose.

    Returns:
        side → the last measured joints.

    Raises:
        RuntimeError: a fault on a bus, or the pose not reached within ``timeout`` s after the motion (the
            arms are left holding).
    """
    states = await asyncio.gather(*(a.exchange(None) for a in arms.values()))
    q = {s: st.position for s, st in zip(arms, states, strict=True)}
    deadline = clock.now()

    async def tick(targets: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        nonlocal deadline
        deadline = max(deadline + period, clock.now())  # late ticks are not made up in a burst
        await clock.sleep_until(deadline)
        sts = await asyncio.gather(*(arms[s].exchange(targets[s]) for s in arms))
        faults = [f for a in arms.values() for f in a.faults()]
        if faults:
            for a in arms.values():
                await a.hold()
            raise RuntimeError(f"{faults[0].message}")
        return {s: st.position for s, st in zip(arms, sts, strict=True)}

    target = q
    for pose in poses:
        q1 = {s: arms[s].limits.clip(np.asarray(pose[s], float)) for s in arms}
        q0 = target
        dist = max(float(np.max(np.abs(q1[s] - q0[s]))) for s in arms)
        duration = 0.5 * np.pi * dist / speed  # the cosine profile's peak speed is `speed`
        t0 = clock.now()
        while True:
            # By elapsed time, not by tick count: ticks delayed by the host do not slow the motion down.
            a = min(1.0, (clock.now() - t0) / duration) if duration > 0 else 1.0
            s_ = 0.5 - 0.5 * np.cos(np.pi * a)
            q = await tick({s: q0[s] + s_ * (q1[s] - q0[s]) for s in arms})
            if a >= 1.0:
                break
        target = q1
        for _ in range(round(dwell / period)):
            q = await tick(target)
    t_end = clock.now() + timeout
    while True:
        err = max(float(np.max(np.abs(q[s] - target[s]))) for s in arms)
        if err <= tolerance:
            return q
        if clock.now() > t_end:
            for a in arms.values():
                await a.hold()
            worst = max(arms, key=lambda s: float(np.max(np.abs(q[s] - target[s]))))
            j = int(np.argmax(np.abs(q[worst] - target[worst])))
            raise RuntimeError(
                f"pose not reached: {worst} joint{j + 1} at {q[worst][j]:.3f} rad, target {target[worst][j]:.3f} "
                f"(error {err:.3f} rad)"
            )
        q = await tick(target)


__all__ = ["TwinProcess", "move_through"]
