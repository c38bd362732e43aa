"""``hilrt bench sim`` runs and its bare-PyBullet baseline simulates the same throw (no timing asserted)."""

from __future__ import annotations

import json

import pytest

from hilrt.cli import main as cli_main

pytestmark = pytest.mark.physics


def test_bench_sim_reports_both_columns_for_the_same_throw(capsys):
    assert cli_main(["bench", "sim", "--repeats", "1", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["throw"]["executed_ok"] and out["throw"]["landing_point_m"] is not None
    # Same scene, same servo commands: the ball ends where it ended in the hilrt rollout.
    assert out["throw"]["ball_final_bare_m"] == pytest.approx(out["throw"]["ball_final_hilrt_m"], abs=1e-3)
    assert out["hilrt"]["steps"] == out["bare"]["steps"] == out["bare_ball_untouched"]["steps"]
    assert out["backend"] == out["engine"] == "pybullet"
    for column in ("hilrt", "bare", "bare_ball_untouched"):
        assert out[column]["realtime_factor_median"] > 0
    assert set(out["goals"]) == {"overhead_pct_max", "realtime_factor_min"}


def test_bench_sim_rejects_bad_arguments(capsys):
    assert cli_main(["bench", "sim", "--repeats", "0"]) == 2
    assert "repeats" in capsys.readouterr().err
    assert cli_main(["bench", "sim", "--repeats", "1", "--backend", "nonesuch"]) == 2
    assert "nonesuch" in capsys.readouterr().err
    assert cli_main(["bench", "sim", "--repeats", "1", "--option", "flight_world"]) == 2
    assert "KEY=VALUE" in capsys.readouterr().err
    assert cli_main(["bench", "sim", "--repeats", "1", "--option", "no_such_option=1"]) == 2
    assert "no_such_option" in capsys.readouterr().err


def test_bench_sim_measures_a_lever_switched_off(capsys):
    """With the flight world off the backend steps the whole scene all along; the same throw either way."""
    assert cli_main(["bench", "sim", "--repeats", "1", "--json", "--option", "flight_world=false"]) == 0
    off = json.loads(capsys.readouterr().out)
    assert off["options"] == {"flight_world": False}
    assert cli_main(["bench", "sim", "--repeats", "1", "--json"]) == 0
    on = json.loads(capsys.readouterr().out)
    assert on["throw"]["landing_point_m"] == pytest.approx(off["throw"]["landing_point_m"], abs=1e-9)
    assert on["throw"]["ball_final_bare_m"] == pytest.approx(on["throw"]["ball_final_hilrt_m"], abs=1e-3)
