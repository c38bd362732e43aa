"""The demonstration loader (CSV/NPZ checks) and the shipped demonstration."""

from pathlib import Path

import numpy as np
import pytest

from hilrt.motion.demonstration import (
    DemonstrationError,
    all_joint_names,
    load_demonstration,
    save_demonstration,
)

ROOT = Path(__file__).resolve().parents[1]
DEMO = ROOT / "data" / "demo_throw.csv"


def _write(path: Path, header: list[str], rows: np.ndarray, comment: str = "") -> Path:
    with path.open("w") as fh:
        fh.write(comment)
        fh.write(",".join(header) + "\n")
        for r in rows:
            fh.write(",".join(f"{v:.6f}" for v in r) + "\n")
    return path


def _rows(n: int = 20) -> np.ndarray:
    t = np.arange(n) / 250
    return np.column_stack([t] + [0.1 * np.sin(t * (k + 1)) for k in range(12)])


def test_shipped_demo_loads_and_is_the_seeds_kind():
    d = load_demonstration(DEMO)
    assert d.rate == pytest.approx(250.0)
    assert d.q["left"].shape == d.q["right"].shape == (d.t.size, 6)
    for side in ("left", "right"):
        q = d.q[side]
        # joints 2-4 swing (shoulder lift, elbow, wrist-1 move); the others stay put
        assert np.ptp(q[:, 1]) > 0.4 and np.ptp(q[:, 2]) > 0.5 and np.ptp(q[:, 3]) > 0.02
        assert np.ptp(q[:, 0]) < 0.02 and np.ptp(q[:, 4]) < 0.02
        # back-swing first: shoulder lift rises before it falls
        k = np.argmax(q[:, 1])
        assert q[k, 1] > q[0, 1] + 0.1 and q[-1, 1] < q[0, 1] - 0.3
        # the forward swing stops hard: its last 10 % takes the speed from its peak to rest
        v = np.abs(np.gradient(q[:, 2], d.t))
        peak = int(np.argmax(v))
        assert v[peak] > 2.5 and v[min(peak + 15, v.size - 1)] < 0.3 * v[peak]
    # two people: the right arm is the mirror of the left, but not exactly
    diff = np.abs(d.q["right"] * np.array([-1, 1, 1, -1, 1, -1]) - d.q["left"])
    assert 1e-4 < diff.max() < 0.05


def test_shipped_demo_throws_toward_the_hoop():
    import sys

    sys.path.insert(0, str(ROOT / "tools"))
    import make_demo

    c = make_demo.check(load_demonstration(DEMO))
    assert 35 < c["release_angle_deg"] < 75  # forward-up
    assert c["release_speed"] > 2.0
    assert c["min_hoop_distance"] < 0.6
    assert c["hold_separation_max"] < 0.012
    assert c["peak_joint_speed"] < np.pi


def test_make_demo_is_reproducible(tmp_path):
    import sys

    sys.path.insert(0, str(ROOT / "tools"))
    import make_demo

    p = save_demonstration(make_demo.make(), tmp_path / "d.csv", comment="x")
    a = load_demonstration(p)
    b = load_demonstration(DEMO)
    np.testing.assert_allclose(a.q["left"], b.q["left"], atol=1e-6)


def test_npz_round_trip(tmp_path):
    d = load_demonstration(DEMO)
    p = save_demonstration(d, tmp_path / "d.npz")
    e = load_demonstration(p)
    np.testing.assert_allclose(e.q["right"], d.q["right"], atol=1e-6)
    np.savez(tmp_path / "lr.npz", t=d.t, left=d.q["left"], right=d.q["right"])
    f = load_demonstration(tmp_path / "lr.npz")
    np.testing.assert_allclose(f.q["left"], d.q["left"])


def test_time_starts_at_zero(tmp_path):
    r = _rows()
    r[:, 0] += 12.5
    d = load_demonstration(_write(tmp_path / "a.csv", ["t", *all_joint_names()], r))
    assert d.t[0] == 0.0


@pytest.mark.parametrize(
    ("mutate", "message"),
    [
        (lambda h, r: (h[:-1], r[:, :-1]), "missing joint column"),
        (lambda h, r: ([*h[:1], "left_joint7", *h[2:]], r), "missing joint column"),
        (lambda h, r: ([*h, "left_jiont2"], np.column_stack([r, r[:, 1]])), "unknown column"),
        (lambda h, r: (["time_ms", *h[1:]], r), "time column"),
        (lambda h, r: (h, np.vstack([r[:5], r[4:]])), "strictly increasing"),
        (lambda h, r: (h, r * np.r_[1000.0, np.ones(12)]), "milliseconds"),
        (
            lambda h, r: (h, r * np.r_[1.0, np.full(12, 180 / np.pi)] + np.r_[0.0, np.full(12, 20.0)]),
            "degrees",
        ),
        (lambda h, r: (h, r[:3]), "at least 5"),
    ],
)
def test_bad_csv_is_a_clear_error(tmp_path, mutate, message):
    h, r = mutate(["t", *all_joint_names()], _rows())
    with pytest.raises(DemonstrationError, match=message):
        load_demonstration(_write(tmp_path / "bad.csv", h, r))


def test_limits_units_and_formats(tmp_path):
    r = _rows()
    r[7, 2] = 1.7  # left_joint2 beyond π/2
    with pytest.raises(DemonstrationError, match=r"left_joint2 .* row 7"):
        load_demonstration(_write(tmp_path / "lim.csv", ["t", *all_joint_names()], r))
    deg = _rows() * np.r_[1.0, np.full(12, 180 / np.pi)]
    p = _write(tmp_path / "deg.csv", ["t", *all_joint_names()], deg, comment="# units: deg\n")
    np.testing.assert_allclose(load_demonstration(p).q["left"][:, 0], _rows()[:, 1], atol=1e-5)
    with pytest.raises(DemonstrationError, match="declares units"):
        load_demonstration(p, units="rad")
    with pytest.raises(DemonstrationError, match="not found"):
        load_demonstration(tmp_path / "nope.csv")
    (tmp_path / "x.txt").write_text("t\n")
    with pytest.raises(DemonstrationError, match="format"):
        load_demonstration(tmp_path / "x.txt")
    bad = tmp_path / "bad.csv"
    bad.write_text("t," + ",".join(all_joint_names()) + "\n0," + ",".join(["a"] * 12) + "\n")
    with pytest.raises(DemonstrationError, match="row 1"):
        load_demonstration(bad)
