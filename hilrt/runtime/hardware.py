"""The seam between the runtime and an arm: :class:`HardwareInterface`.

Simulated arms (``hilrt_pybullet``), Dynamixel arms (``hilrt_dynamixel``) and test doubles implement it;
the runtime never knows which.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

from hilrt.types import Fault, JointCommand, JointLimits, JointState


@runtime_checkable
class HardwareInterface(Protocol):
    """One arm in position mode.

    ``read`` returns the latest state; ``write`` sends a position command (the runtime has already clamped
    it to :attr:`limits`). ``enable`` turns torque on, ``disable`` turns it off. ``hold`` makes the arm keep
    its present position (the runtime calls it on completion, cancel, tolerance violation and faults).
    ``faults`` returns and clears what the hardware reported since the last call.
    """

    side: str
    joint_names: tuple[str, ...]
    limits: JointLimits

    async def read(self) -> JointState: ...

    async def write(self, command: JointCommand) -> None: ...

    async def enable(self) -> None: ...

    async def disable(self) -> None: ...

    async def hold(self) -> None: ...

    def faults(self) -> list[Fault]: ...
