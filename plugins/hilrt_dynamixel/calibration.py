"""Joint directions and homing offsets of one arm, and the check of a present pose against its home.

The servos count in their own frame; the robot model (:mod:`hilrt.motion.robot_model`) in the URDF's. Per
joint k::

    servo_rad[k] = direction[k] · q[k] + offset[k]        q[k] = direction[k] · (servo_rad[k] − offset[k])

``direction`` is +1 or −1 (a servo mounted the other way round, or a mirrored arm wired like the other),
``offset`` (rad) is where the servo's zero sits in the model frame. :class:`~hilrt_dynamixel.arm.DynamixelArm`
applies these in one place (its pulse conversions); nothing else converts servo values.

:func:`home_check` compares a present pose with the pose the arm is known to rest in (``home``) and says,
per joint that is off by more than a tolerance, whether a flipped direction would explain it (then the
reading is ≈ −home) or by how much the offset is wrong.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from hilrt.motion import robot_model as rm


@dataclass(frozen=True)
class Calibration:
    """Directions and offsets of one arm's six joints.

    Attributes:
        directions: array, shape (6,), each +1.0 or −1.0.
        offsets: array, shape (6,), rad.
    """

    directions: np.ndarray
    offsets: np.ndarray

    @classmethod
    def of(
        cls, directions: Sequence[int] | None = None, offsets: Sequence[float] | None = None
    ) -> Calibration:
        d = np.ones(rm.N_JOINTS) if directions is None else np.asarray(directions, dtype=float)
        o = np.zeros(rm.N_JOINTS) if offsets is None else np.asarray(offsets, dtype=float)
        if d.shape != (rm.N_JOINTS,) or not np.all(np.abs(d) == 1.0):
            raise ValueError(f"directions: {rm.N_JOINTS} values, each 1 or -1")
        if o.shape != (rm.N_JOINTS,) or not np.all(np.isfinite(o)):
            raise ValueError(f"offsets: {rm.N_JOINTS} finite values, rad")
        return cls(d, o)

    @property
    def identity(self) -> bool:
        return bool(np.all(self.directions == 1.0) and np.all(self.offsets == 0.0))

    def to_servo(self, q: np.ndarray) -> np.ndarray:
        """Model-frame angles (…, 6) → servo-frame angles (…, 6), rad."""
        return self.directions * np.asarray(q, dtype=float) + self.offsets

    def from_servo(self, s: np.ndarray) -> np.ndarray:
        """Servo-frame angles (…, 6) → model-frame angles (…, 6), rad."""
        return self.directions * (np.asarray(s, dtype=float) - self.offsets)

    def velocity_from_servo(self, v: np.ndarray) -> np.ndarray:
        """Servo-frame velocities (…, 6) → model frame, rad/s."""
        return self.directions * np.asarray(v, dtype=float)

    def servo_limits(self, lower: np.ndarray, upper: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The model's joint range [lower, upper] (each shape (6,)) in the servo frame: (min, max)."""
        a, b = self.to_servo(lower), self.to_servo(upper)
        return np.minimum(a, b), np.maximum(a, b)


@dataclass(frozen=True)
class HomeError:
    """One joint away from home: what was read, what was expected, and the likely cause."""

    side: str
    joint: int  # 0-based
    present: float
    home: float
    flipped: bool  # a flipped direction explains the reading

    @property
    def name(self) -> str:
        return f"{self.side}_{rm.JOINTS[self.joint]}"

    @property
    def error(self) -> float:
        return self.present - self.home

    def message(self, cal: Calibration | None = None) -> str:
        k = self.joint
        head = (
            f"{self.name} ({rm.SEED_NAMES[rm.JOINTS[k]]}) reads {self.present:+.3f} rad, home is "
            f"{self.home:+.3f} rad (off by {self.error:+.3f} rad, {np.degrees(self.error):+.1f}°)"
        )
        if self.flipped:
            now = int(cal.directions[k]) if cal is not None else None
            fix = f" (set backend.{self.side}.directions[{k}] to {-now})" if now is not None else ""
            return head + f": the reading is the home mirrored: its direction looks flipped{fix}"
        if cal is not None:
            # q = d·(s − o): the offset that makes this reading read home is o + d·error.
            new = float(cal.offsets[k] + cal.directions[k] * self.error)
            return (
                head + f": homing offset wrong? backend.{self.side}.offsets[{k}] = {new:.4f} would read home"
            )
        return head


def home_check(
    side: str,
    present: np.ndarray,
    home: np.ndarray,
    tolerance: float,
) -> list[HomeError]:
    """Joints of ``present`` (shape (6,), model frame) further than ``tolerance`` rad from ``home``.

    A joint counts as flipped when its mirrored reading (−present) is within ``tolerance`` of home while the
    reading itself is not: a joint whose home is 0 cannot reveal a flip (park the arm away from zero).
    """
    present = np.asarray(present, dtype=float)
    home = np.asarray(home, dtype=float)
    out = []
    for k in range(rm.N_JOINTS):
        if abs(present[k] - home[k]) > tolerance:
            flipped = abs(-present[k] - home[k]) <= tolerance
            out.append(HomeError(side, k, float(present[k]), float(home[k]), flipped))
    return out


__all__ = ["Calibration", "HomeError", "home_check"]
