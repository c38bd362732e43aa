"""The legacy PRO control table: models, units and the refusal of unknown models."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hilrt_dynamixel import control_table as ct


def test_units_match_the_spec() -> None:
    h54, h42 = ct.model_info(54024), ct.model_info(51200)
    assert 1.0 / h54.pulses_per_rad == pytest.approx(1.251823e-5, rel=1e-6)
    assert 1.0 / h42.pulses_per_rad == pytest.approx(2.068538e-5, rel=1e-6)
    assert h54.velocity_raw_per_rad_s == pytest.approx(4793.0055, rel=1e-6)
    assert h42.velocity_raw_per_rad_s == pytest.approx(2900.5998, rel=1e-6)


def test_conversions_round_trip_within_one_pulse() -> None:
    rng = np.random.default_rng(0)
    q = rng.uniform(-math.pi, math.pi, 100)
    for m in ct.MODELS.values():
        back = m.pulse_to_rad(m.rad_to_pulse(q))
        assert np.max(np.abs(back - q)) <= 0.5 / m.pulses_per_rad + 1e-12
        v = rng.uniform(-3.0, 3.0, 10)
        assert np.allclose(m.raw_to_rad_s(m.rad_s_to_raw(v)), v, atol=1.0 / m.velocity_raw_per_rad_s)


def test_limits_cover_half_a_turn() -> None:
    for m in ct.MODELS.values():
        assert m.pulse_to_rad(m.position_limit) == pytest.approx(math.pi, rel=1e-5)


@pytest.mark.parametrize("number", [54025, 2020, 1234])
def test_unknown_models_are_refused_clearly(number: int) -> None:
    with pytest.raises(ct.UnknownModelError, match=f"model number {number}.*not supported"):
        ct.model_info(number)
    if number == 54025:
        with pytest.raises(ct.UnknownModelError, match="different control table"):
            ct.model_info(number)
