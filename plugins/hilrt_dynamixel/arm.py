"""One Manipulator-H arm on a Dynamixel PRO bus: :class:`DynamixelArm`, the
:class:`~hilrt.runtime.hardware.HardwareInterface`.

Per control tick the runtime calls ``read`` (one SYNC_READ of Present Position + Present Velocity, 8 bytes
from address 611, from all six servos) and ``write`` (one SYNC_WRITE of Goal Position, no reply). A bus that
does not answer after the driver's retries (timeouts, bad CRCs, replies that do not fit) becomes a
``bus_timeout`` :class:`~hilrt.types.Fault` for ``faults()``; the reading is then the previous one (same ``t``:
stale), so the runtime's watchdog sees it too. A status with the Alert bit makes the arm read that servo's
Hardware Error Status (892) once and report a ``hardware_error`` fault naming arm, joint, servo id and the
decoded bits; the servo has dropped its torque, and :meth:`enable` refuses to run it again
(:class:`ServoHardwareError`) until ``hilrt dxl reboot``.
"""

from __future__ import annotations

import contextlib
import logging
import struct
from collections.abc import Sequence

import numpy as np

from hilrt.motion import robot_model as rm
from hilrt.runtime import manipulator_h_limits
from hilrt.runtime.clock import Clock
from hilrt.types import Fault, JointCommand, JointLimits, JointState
from hilrt_dynamixel import control_table as ct
from hilrt_dynamixel import protocol as pr
from hilrt_dynamixel.calibration import Calibration
from hilrt_dynamixel.driver import BusError, DynamixelBus, PreemptedError, StatusError

log = logging.getLogger("hilrt.dynamixel")

_READ_ADDR = ct.PRESENT_POSITION[0]
_READ_LEN = ct.PRESENT_POSITION[1] + ct.PRESENT_VELOCITY[1]


class ServoHardwareError(RuntimeError):
    """A servo is in hardware error (it dropped its torque); it needs the cause fixed and a REBOOT.
    ``str()`` is meant for users; ``errors`` maps servo id → Hardware Error Status bits."""

    fault_kind = "hardware_error"  # how a failed rollout names it (hilrt.learn.episode)

    def __init__(self, message: str, errors: dict[int, int]) -> None:
        super().__init__(message)
        self.errors = errors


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
        self.hardware_errors: dict[int, int] = {}
        """servo id → Hardware Error Status bits, for servos that reported one (cleared by :meth:`connect`)."""
        self.last_torque_off = None
        """The :class:`~hilrt_dynamixel.driver.TorqueOff` of the last :meth:`disable`."""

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
        self.hardware_errors = {}
        for i in self.ids:
            bits = await self.bus.read(i, ct.HARDWARE_ERROR_STATUS)
            if bits:
                self.hardware_errors[i] = bits
        if self.hardware_errors:
            raise ServoHardwareError(self._hw_message(), dict(self.hardware_errors))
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

    def joint_of(self, dxl_id: int) -> str:
        return self.joint_names[self.ids.index(dxl_id)]

    def _hw_message(self) -> str:
        parts = [
            f"{self.side} arm, joint {self.joint_of(i)} (servo {i}): hardware error "
            f"{pr.describe_hardware_error(bits) or 'unknown bits'} (Hardware Error Status {bits:#04x})"
            for i, bits in sorted(self.hardware_errors.items())
        ]
        ids = ",".join(str(i) for i in sorted(self.hardware_errors))
        return (
            "; ".join(parts)
            + f"; the servo dropped its torque. Fix the cause, then `hilrt dxl reboot --port {self.bus.port} "
            f"--ids {ids}`"
        )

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

    def _decode(self, replies: dict) -> tuple[np.ndarray, np.ndarray]:
        """Model-frame positions (rad) and velocities (rad/s), shape (6,), from replies of 8 data bytes each (the
        driver accepts no other length)."""
        raw = np.array([struct.unpack_from("<ii", replies[i].data) for i in self.ids], dtype=float)
        return self.from_pulses(raw[:, 0]), self.calibration.velocity_from_servo(raw[:, 1] / self._vpr)

    def _fault(self, kind: str, message: str) -> None:
        self._faults.append(Fault(kind, message, t=self.clock.now(), side=self.side))

    # -- HardwareInterface ----------------------------------------------------------------------------------
    async def read(self) -> JointState:
        try:
            replies = await self.bus.sync_read(_READ_ADDR, _READ_LEN, self.ids)
        except BusError as exc:
            return self._failed_read(exc)
        return await self._accept(replies)

    def _failed_read(self, exc: BusError) -> JointState:
        if not isinstance(exc, PreemptedError):  # a torque-off took the bus: not a fault of its own
            self._fault("bus_timeout", f"{self.side} arm: {exc}")
        if self.last is None:
            raise exc
        return self.last

    async def _accept(self, replies: dict) -> JointState:
        q, qd = self._decode(replies)
        self.last = JointState(t=self.clock.now(), position=q, velocity=qd)
        alerts = [i for i in self.ids if replies[i].error & pr.ALERT and i not in self.hardware_errors]
        if alerts:
            await self._read_hardware_errors(alerts)
        return self.last

    async def _read_hardware_errors(self, ids: list[int]) -> None:
        """Read and report Hardware Error Status of servos that raised Alert (once per servo until reboot)."""
        for i in ids:
            try:
                bits = await self.bus.read(i, ct.HARDWARE_ERROR_STATUS, timeout=max(self.bus.timeout, 0.02))
            except (BusError, StatusError) as exc:
                bits = -1
                log.error(
                    "%s arm servo %d: Alert, and Hardware Error Status unreadable: %s", self.side, i, exc
                )
            self.hardware_errors[i] = bits if bits > 0 else 0xFF
        self._fault("hardware_error", self._hw_message())

    async def write(self, command: JointCommand) -> None:
        q = np.minimum(np.maximum(command.position, self.limits.lower), self.limits.upper)
        with contextlib.suppress(PreemptedError):  # a torque-off took the bus: this goal must not follow it
            await self.bus.sync_write(ct.GOAL_POSITION, self.to_pulses(q))

    async def exchange(self, q: np.ndarray | None) -> JointState:
        """Goals (or none) and a reading in one bus transaction (``prepare`` and the benchmark use it)."""
        goals = None if q is None else self.to_pulses(self.limits.clip(q))
        try:
            replies = await self.bus.exchange(ct.GOAL_POSITION, goals, _READ_ADDR, _READ_LEN, self.ids)
        except BusError as exc:
            return self._failed_read(exc)
        return await self._accept(replies)

    async def enable(self) -> None:
        """Torque on, servo by servo (each confirmed); the servos hold where they are.

        :class:`ServoHardwareError` if a servo reported a hardware error: it is not retried until rebooted."""
        self.check_hardware()
        for i in self.ids:
            try:
                await self.bus.write(i, ct.TORQUE_ENABLE, 1)
            except (BusError, StatusError) as exc:
                self._fault("enable_failed", str(exc))
                return
        self.enabled = True

    def check_hardware(self) -> None:
        """:class:`ServoHardwareError` if a servo of this arm reported a hardware error (until reconnected
        after ``hilrt dxl reboot``): a run never retries such a servo."""
        if self.hardware_errors:
            raise ServoHardwareError(self._hw_message(), dict(self.hardware_errors))

    async def disable(self, t_event: float | None = None) -> None:
        """Torque off, ahead of anything queued on the bus (one broadcast WRITE: it needs no reply), then
        confirmed by reading Torque Enable back; servos that do not confirm are a ``torque_off_unconfirmed``
        fault (and an error in the log). ``t_event``: ``perf_counter()`` of the triggering event (latency)."""
        try:
            res = await self.bus.torque_off(self.ids, t_event)
        except BusError as exc:
            log.error("%s arm: TORQUE OFF FAILED: %s", self.side, exc)
            self._fault("torque_off_unconfirmed", f"{self.side} arm: torque off failed: {exc}")
            self.enabled = False
            return
        self.last_torque_off = res
        if not res.ok:
            joints = ", ".join(f"{self.joint_of(i)} (servo {i})" for i in res.unconfirmed)
            self._fault(
                "torque_off_unconfirmed",
                f"{self.side} arm: torque off not confirmed by {joints} after {res.sent} packet(s)",
            )
        self.enabled = False

    async def hold(self) -> None:
        """Goal := present position (a fresh reading if the bus answers, else the last good one)."""
        state = self.last
        try:
            replies = await self.bus.sync_read(_READ_ADDR, _READ_LEN, self.ids)
            q, qd = self._decode(replies)
            state = self.last = JointState(t=self.clock.now(), position=q, velocity=qd)
        except BusError as exc:
            log.warning("%s arm: hold uses the last reading (%s)", self.side, exc)
        if state is not None:
            try:
                await self.bus.sync_write(ct.GOAL_POSITION, self.to_pulses(state.position))
            except BusError as exc:
                log.error("%s arm: hold failed: %s", self.side, exc)

    def faults(self) -> list[Fault]:
        out, self._faults = self._faults, []
        return out


__all__ = ["DynamixelArm", "ServoHardwareError"]
