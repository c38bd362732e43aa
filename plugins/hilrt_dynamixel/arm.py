"""One Manipulator-H arm on a Dynamixel PRO bus: :class:`DynamixelArm`, the
:class:`~hilrt.runtime.hardware.HardwareInterface`.

Per control tick the runtime calls ``read`` (one SYNC_READ of Present Position + Present Velocity, 8 bytes
from address 611, from all six servos) and ``write`` (one SYNC_WRITE of Goal Position, no reply). A bus that
does not answer after the driver's retries, a reply with a bad CRC that the retry did not fix, or a status
with the Alert bit become :class:`~hilrt.types.Fault` s for ``faults()``; the reading is then the previous
one (same ``t``: stale), so the runtime's watchdog sees it too.
"""

from __future__ import annotations

import logging
import struct
from collections.abc import Sequence

import numpy as np

from hilrt.motion import robot_model as rm
from hilrt.runtime import manipulator_h_limits
from hilrt.runtime.clock import Clock
from hilrt.types import Fault, JointCommand, JointLimits, JointState
from hilrt_dynamixel import control_table as ct
from hilrt_dynamixel.calibration import Calibration
from hilrt_dynamixel.driver import BusError, DynamixelBus, StatusError

log = logging.getLogger("hilrt.dynamixel")

_READ_ADDR = ct.PRESENT_POSITION[0]
_READ_LEN = ct.PRESENT_POSITION[1] + ct.PRESENT_VELOCITY[1]


class DynamixelArm:
    """One arm: six servos on one bus.

    Args:
        side: "left" or "right". bus: its :class:`~hilrt_dynamixel.driver.DynamixelBus`.
        ids: servo ids of joints 1..6. clock: the runtime's clock (stamps readings).
        return_delay: Return Delay Time to program (2 µs units) at :meth:`connect`.
        calibration: joint directions and homing offsets (:mod:`~hilrt_dynamixel.calibration`); applied
            here, in :meth:`to_pulses` and :meth:`_decode`, and nowhere else.
        write_limits: at :meth:`connect`, program Velocity Limit and Min/Max Position Limit from the robot
            model (so a servo refuses a goal outside the model's range even if the software had a bug).

    Attributes:
        models: per joint, the :class:`~hilrt_dynamixel.control_table.ModelInfo` found at :meth:`connect`.
        last: the last good reading.
    """

    def __init__(
        self,
        side: str,
        bus: DynamixelBus,
        ids: Sequence[int],
        clock: Clock,
        return_delay: int = 0,
        calibration: Calibration | None = None,
        write_limits: bool = True,
    ) -> None:
        self.side = side
        self.bus = bus
        self.ids = tuple(ids)
        self.clock = clock
        self.return_delay = return_delay
        self.calibration = calibration if calibration is not None else Calibration.of()
        self.write_limits = write_limits
        self.joint_names = rm.joint_names(side)
        self.limits: JointLimits = manipulator_h_limits()
        if len(self.ids) != len(self.joint_names):
            raise ValueError(f"{side}: {len(self.ids)} ids for {len(self.joint_names)} joints")
        self.models: list[ct.ModelInfo] = []
        self._ppr = np.ones(len(self.ids))
        self._vpr = np.ones(len(self.ids))
        self._faults: list[Fault] = []
        self.last: JointState | None = None
        self.enabled = False

    # -- setup ----------------------------------------------------------------------------------------------
    async def connect(self) -> None:
        """Open the bus, identify every servo (refusing unknown models), program Return Delay Time."""
        await self.bus.open()
        models = []
        for i in self.ids:
            found = await self.bus.ping(i)
            if found is None:
                raise BusError(f"{self.side} arm: servo {i} does not answer PING on {self.bus.port}")
            models.append(ct.model_info(found[0]))
        self.models = models
        self._ppr = np.array([m.pulses_per_rad for m in models])
        self._vpr = np.array([m.velocity_raw_per_rad_s for m in models])
        eeprom = {i: {} for i in self.ids}
        for i in self.ids:
            if await self.bus.read(i, ct.RETURN_DELAY_TIME) != self.return_delay:
                eeprom[i][ct.RETURN_DELAY_TIME] = self.return_delay
        if self.write_limits:
            for i, (item, value) in self._limit_registers():
                if await self.bus.read(i, item, signed=True) != value:
                    eeprom[i][item] = value
        for i, items in eeprom.items():
            if items and await self.bus.read(i, ct.TORQUE_ENABLE):
                # EEPROM is writable only with torque off, and torque off drops a holding arm: leave it.
                log.warning(
                    "%s arm: servo %d holds (torque on); not programming %s (EEPROM needs torque off)",
                    self.side,
                    i,
                    ", ".join(str(a) for a, _ in items),
                )
                continue
            if items:
                for item, value in items.items():
                    await self.bus.write(i, item, value)
        self.last = None
        await self.read()

    def _limit_registers(self) -> list[tuple[int, tuple[tuple[int, int], int]]]:
        """(id, (register, value)) for Velocity Limit and Min/Max Position Limit from the robot model, in the
        servo frame (calibration applied) and within what each model allows."""
        lo, hi = self.calibration.servo_limits(self.limits.lower, self.limits.upper)
        out = []
        for k, (i, m) in enumerate(zip(self.ids, self.models, strict=True)):
            cap = m.position_limit
            pmin = int(max(-cap, np.floor(lo[k] * m.pulses_per_rad)))
            pmax = int(min(cap, np.ceil(hi[k] * m.pulses_per_rad)))
            vel = int(min(m.velocity_limit, round(float(self.limits.velocity[k]) * m.velocity_raw_per_rad_s)))
            out += [
                (i, (ct.VELOCITY_LIMIT, vel)),
                (i, (ct.MIN_POSITION_LIMIT, pmin)),
                (i, (ct.MAX_POSITION_LIMIT, pmax)),
            ]
        return out

    # -- conversions ----------------------------------------------------------------------------------------
    # The only place servo values and model-frame angles meet (calibration applied here).
    def to_pulses(self, q: np.ndarray) -> dict[int, int]:
        """Model-frame angles, shape (6,) → Goal Position pulses per id."""
        p = np.rint(self.calibration.to_servo(q) * self._ppr).astype(np.int64)
        return dict(zip(self.ids, p.tolist(), strict=True))

    def from_pulses(self, pulses: Sequence[float]) -> np.ndarray:
        """Present Position pulses (joint order) → model-frame angles, shape (6,)."""
        return self.calibration.from_servo(np.asarray(pulses, dtype=float) / self._ppr)

    def _decode(self, replies: dict) -> tuple[np.ndarray, np.ndarray, int]:
        raw = np.array([struct.unpack("<ii", replies[i].data[:8]) for i in self.ids], dtype=float)
        alert = 0
        for i in self.ids:
            alert |= replies[i].error
        return self.from_pulses(raw[:, 0]), self.calibration.velocity_from_servo(raw[:, 1] / self._vpr), alert

    def _fault(self, kind: str, message: str) -> None:
        self._faults.append(Fault(kind, message, t=self.clock.now(), side=self.side))

    # -- HardwareInterface ----------------------------------------------------------------------------------
    async def read(self) -> JointState:
        try:
            replies = await self.bus.sync_read(_READ_ADDR, _READ_LEN, self.ids)
        except BusError as exc:
            self._fault("bus_timeout", str(exc))
            if self.last is None:
                raise
            return self.last
        return self._accept(replies)

    def _accept(self, replies: dict) -> JointState:
        q, qd, err = self._decode(replies)
        if err:
            self._fault("servo_error", f"{self.side} arm status error: {err:#04x}")
        self.last = JointState(t=self.clock.now(), position=q, velocity=qd)
        return self.last

    async def write(self, command: JointCommand) -> None:
        q = np.minimum(np.maximum(command.position, self.limits.lower), self.limits.upper)
        self.bus.sync_write(ct.GOAL_POSITION, self.to_pulses(q))

    async def exchange(self, q: np.ndarray | None) -> JointState:
        """Goals (or none) and a reading in one bus transaction (``prepare`` and the benchmark use it)."""
        goals = None if q is None else self.to_pulses(self.limits.clip(q))
        try:
            replies = await self.bus.exchange(ct.GOAL_POSITION, goals, _READ_ADDR, _READ_LEN, self.ids)
        except BusError as exc:
            self._fault("bus_timeout", str(exc))
            if self.last is None:
                raise
            return self.last
        return self._accept(replies)

    async def enable(self) -> None:
        """Torque on, servo by servo (each confirmed); the servos hold where they are."""
        for i in self.ids:
            try:
                await self.bus.write(i, ct.TORQUE_ENABLE, 1)
            except (BusError, StatusError) as exc:
                self._fault("enable_failed", str(exc))
                return
        self.enabled = True

    async def disable(self) -> None:
        """Torque off by one broadcast WRITE: no reply needed, so it works on a bus that stopped answering."""
        try:
            self.bus.broadcast_write(ct.TORQUE_ENABLE, 0)
        except BusError as exc:
            log.error("%s arm: torque off failed: %s", self.side, exc)
        self.enabled = False

    async def hold(self) -> None:
        """Goal := present position (a fresh reading if the bus answers, else the last good one)."""
        state = self.last
        try:
            replies = await self.bus.sync_read(_READ_ADDR, _READ_LEN, self.ids)
            state = self._accept(replies)
        except BusError:
            pass
        if state is not None:
            try:
                self.bus.sync_write(ct.GOAL_POSITION, self.to_pulses(state.position))
            except BusError as exc:
                log.error("%s arm: hold failed: %s", self.side, exc)

    def faults(self) -> list[Fault]:
        out, self._faults = self._faults, []
        return out


__all__ = ["DynamixelArm"]
