"""The legacy Dynamixel PRO control table, model numbers and unit conversions (shared/specs/dynamixel-pro.md).

The three Manipulator-H servos (H54-200-S500-R, H54-100-S500-R, H42-20-S300-R) share one table; they differ in
encoder resolution, velocity unit and limits. Anything else (PRO(A) firmware, PRO+, P series) has a different
table and is refused by :func:`model_info`.

>>> m = model_info(54024)
>>> m.name, round(m.rad_to_pulse(3.141592653589793))
('H54-200-S500-R', 250962)
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

# (address, size) of the items the driver and the emulator use.
MODEL_NUMBER = (0, 2)
FIRMWARE_VERSION = (6, 1)
ID = (7, 1)
BAUD_RATE = (8, 1)
RETURN_DELAY_TIME = (9, 1)
OPERATING_MODE = (11, 1)
HOMING_OFFSET = (13, 4)
VELOCITY_LIMIT = (32, 4)
MAX_POSITION_LIMIT = (36, 4)
MIN_POSITION_LIMIT = (40, 4)
TORQUE_LIMIT = (30, 2)
TORQUE_ENABLE = (562, 1)
GOAL_POSITION = (596, 4)
GOAL_VELOCITY = (600, 4)
GOAL_ACCELERATION = (606, 4)
MOVING = (610, 1)
PRESENT_POSITION = (611, 4)
PRESENT_VELOCITY = (615, 4)
PRESENT_CURRENT = (621, 2)
STATUS_RETURN_LEVEL = (891, 1)
HARDWARE_ERROR_STATUS = (892, 1)

EEPROM_END = 562
"""Addresses below this are EEPROM: writable only with Torque Enable = 0 (else Access Error)."""
TABLE_SIZE = 893

BAUD_RATES: dict[int, int] = {
    0: 9600,
    1: 57600,
    2: 115200,
    3: 1_000_000,
    4: 2_000_000,
    5: 3_000_000,
    6: 4_000_000,
    7: 4_500_000,
    8: 10_500_000,
}


class UnknownModelError(ValueError):
    """A servo whose model number has no control table here. ``str()`` is meant for users."""


@dataclass(frozen=True)
class ModelInfo:
    """One servo model of the legacy PRO table.

    Attributes:
        number: model number (PING / address 0).
        name: ROBOTIS name.
        pulses_per_rev: encoder pulses per output revolution.
        velocity_unit_rpm: one velocity unit in rev/min.
        current_unit_ma: one current unit in mA.
        position_limit: ± default Max/Min Position Limit, pulses.
        velocity_limit: default Velocity Limit, velocity units.
        torque_limit: default Torque Limit, current units.
    """

    number: int
    name: str
    pulses_per_rev: int
    velocity_unit_rpm: float
    current_unit_ma: float
    position_limit: int
    velocity_limit: int
    torque_limit: int

    @property
    def pulses_per_rad(self) -> float:
        return self.pulses_per_rev / (2.0 * math.pi)

    @property
    def velocity_raw_per_rad_s(self) -> float:
        """Velocity units per rad/s (4793.0055 for the H54s, 2900.5998 for the H42)."""
        return 60.0 / (2.0 * math.pi * self.velocity_unit_rpm)

    def rad_to_pulse(self, q: float | np.ndarray) -> np.ndarray:
        return np.rint(np.asarray(q, dtype=float) * self.pulses_per_rad).astype(np.int64)

    def pulse_to_rad(self, p: int | np.ndarray) -> np.ndarray:
        return np.asarray(p, dtype=float) / self.pulses_per_rad

    def rad_s_to_raw(self, v: float | np.ndarray) -> np.ndarray:
        return np.rint(np.asarray(v, dtype=float) * self.velocity_raw_per_rad_s).astype(np.int64)

    def raw_to_rad_s(self, r: int | np.ndarray) -> np.ndarray:
        return np.asarray(r, dtype=float) / self.velocity_raw_per_rad_s


MODELS: dict[int, ModelInfo] = {
    m.number: m
    for m in (
        ModelInfo(54024, "H54-200-S500-R", 501923, 0.00199234, 16.11328, 250961, 17000, 620),
        ModelInfo(53768, "H54-100-S500-R", 501923, 0.00199234, 16.11328, 250961, 17000, 310),
        ModelInfo(51200, "H42-20-S300-R", 303750, 0.00329218, 4.02832, 151875, 10300, 465),
    )
}

_OTHER_TABLES: dict[int, str] = {
    54025: "H54-200-S500-R(A)",
    53769: "H54-100-S500-R(A)",
    51201: "H42-20-S300-R(A)",
    2020: "PRO+ / P series",
    2010: "PRO+ / P series",
    2000: "PRO+ / P series",
}

MANIPULATOR_H_MODELS: tuple[int, ...] = (54024, 54024, 53768, 53768, 51200, 51200)
"""Model numbers of joints 1..6 of one Manipulator-H arm."""


def model_info(number: int) -> ModelInfo:
    """The model's table entry; :class:`UnknownModelError` for anything without the legacy PRO table."""
    m = MODELS.get(number)
    if m is not None:
        return m
    known = ", ".join(f"{k} ({v.name})" for k, v in MODELS.items())
    other = _OTHER_TABLES.get(number)
    why = f" ({other} firmware uses a different control table)" if other else ""
    raise UnknownModelError(
        f"Dynamixel model number {number}{why} is not supported; this driver knows the legacy PRO table of {known}"
    )


__all__ = ["MANIPULATOR_H_MODELS", "MODELS", "ModelInfo", "UnknownModelError", "model_info"]
