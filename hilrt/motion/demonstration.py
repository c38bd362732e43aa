"""Recorded demonstrations: both arms' joint trajectories, loaded from CSV or NPZ and checked.

CSV: optional ``#`` comment lines (``# units: rad`` is honoured), then a header with a time column (``t``,
``time`` or ``t_s``, seconds) and the twelve joint names ``left_joint1`` … ``left_joint6``,
``right_joint1`` … ``right_joint6`` in any order; one row per sample. Extra columns are an error (a typo in a
joint name would otherwise silently drop a joint).

NPZ (what a recorder writes): ``t`` shape (n,), ``q`` shape (n, 12), ``joint_names`` shape (12,) (strings),
optional ``units`` ("rad" or "deg"). Alternatively ``left`` and ``right``, shape (n, 6) each.

Checks: times strictly increasing and in seconds, angles finite and in the unit declared (radians that exceed
2π look like degrees), every joint within its limits (:mod:`hilrt.motion.robot_model`, 0.01 rad slack).
Failures raise :class:`DemonstrationError` naming the file, the column and the row.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hilrt.motion import robot_model as rm
from hilrt.types import SIDES, Trajectory

TIME_COLUMNS = ("t", "time", "t_s")
LIMIT_SLACK = 0.01
"""rad by which a recorded angle may exceed a joint limit (encoder noise at a stop)."""


class DemonstrationError(ValueError):
    """A demonstration file that cannot be used, with the reason."""


@dataclass(frozen=True)
class Demonstration:
    """Both arms' recorded joints.

    Attributes:
        t: array, shape (n,), s from the first sample (so t[0] = 0).
        q: side -> array, shape (n, 6), rad, columns joint1 … joint6.
        source: where it was loaded from, if anywhere.
    """

    t: np.ndarray
    q: dict[str, np.ndarray]
    source: Path | None = None

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0])

    @property
    def rate(self) -> float:
        """Median sampling rate, Hz."""
        return float(1.0 / np.median(np.diff(self.t)))

    def trajectory(self, side: str) -> Trajectory:
        return Trajectory(t=self.t, q=self.q[side], joint_names=rm.joint_names(side))

    def trajectories(self) -> dict[str, Trajectory]:
        return {s: self.trajectory(s) for s in SIDES}

    def column(self, name: str) -> np.ndarray:
        """One joint by its full name, e.g. ``left_joint2``; shape (n,)."""
        side, _, joint = name.partition("_")
        if side not in SIDES or joint not in rm.JOINTS:
            raise KeyError(name)
        return self.q[side][:, rm.JOINTS.index(joint)]


def all_joint_names() -> tuple[str, ...]:
    return rm.joint_names("left") + rm.joint_names("right")


def _fail(path: Path | None, msg: str) -> DemonstrationError:
    where = f"{path}: " if path is not None else ""
    return DemonstrationError(where + msg)


def from_arrays(
    t: np.ndarray, columns: dict[str, np.ndarray], units: str = "rad", source: Path | None = None
) -> Demonstration:
    """Check and assemble a demonstration from a time vector and named joint columns (each shape (n,))."""
    if units not in ("rad", "deg"):
        raise _fail(source, f"units must be 'rad' or 'deg', not {units!r}")
    t = np.asarray(t, dtype=float)
    if t.ndim != 1 or t.size < 5:
        raise _fail(source, f"need at least 5 samples, got {t.size}")
    names = set(columns)
    expected = set(all_joint_names())
    missing = sorted(expected - names, key=all_joint_names().index)
    unknown = sorted(names - expected)
    if missing:
        raise _fail(source, f"missing joint column(s) {', '.join(missing)}")
    if unknown:
        raise _fail(
            source,
            f"unknown column(s) {', '.join(unknown)}; expected a time column and {all_joint_names()[0]} … "
            f"{all_joint_names()[-1]}",
        )
    if not np.all(np.isfinite(t)):
        raise _fail(source, f"time column has a non-finite value at row {int(np.argmin(np.isfinite(t)))}")
    dt = np.diff(t)
    if np.any(dt <= 0):
        row = int(np.argmax(dt <= 0)) + 1
        raise _fail(
            source, f"time must be strictly increasing; row {row} has t={t[row]} after t={t[row - 1]}"
        )
    if np.median(dt) >= 0.5 or t[-1] - t[0] > 600:
        raise _fail(
            source,
            f"time column looks like milliseconds or sample indices (median step {np.median(dt):g}); "
            "expected seconds",
        )
    raw = {}
    for name in all_joint_names():
        v = np.asarray(columns[name], dtype=float)
        if v.shape != t.shape:
            raise _fail(source, f"column {name} has {v.size} samples, time has {t.size}")
        if not np.all(np.isfinite(v)):
            raise _fail(
                source, f"column {name} has a non-finite value at row {int(np.argmin(np.isfinite(v)))}"
            )
        raw[name] = v
    peak_name = max(raw, key=lambda n: float(np.abs(raw[n]).max()))
    peak = float(np.abs(raw[peak_name]).max())
    if units == "rad" and peak > 2 * np.pi + 0.1:
        raise _fail(
            source,
            f"column {peak_name} reaches {peak:.1f}, more than 2π: the angles look like degrees "
            "(set demonstration.units: deg, or '# units: deg' in the file)",
        )
    q = {}
    for side in SIDES:
        cols = []
        for k, name in enumerate(rm.joint_names(side)):
            v = np.radians(raw[name]) if units == "deg" else raw[name]
            lo, hi = rm.LOWER[k] - LIMIT_SLACK, rm.UPPER[k] + LIMIT_SLACK
            bad = (v < lo) | (v > hi)
            if np.any(bad):
                row = int(np.argmax(bad))
                raise _fail(
                    source,
                    f"column {name} is {v[row]:.4f} rad at row {row} (t={t[row]:.3f} s), outside the joint "
                    f"limits [{rm.LOWER[k]:.4f}, {rm.UPPER[k]:.4f}]",
                )
            cols.append(v)
        q[side] = np.stack(cols, axis=1)
    return Demonstration(t=t - t[0], q=q, source=source)


def _load_csv(path: Path, units: str | None) -> Demonstration:
    declared = None
    with path.open(newline="") as fh:
        lines = fh.read().splitlines()
    body = []
    for line in lines:
        s = line.strip()
        if not s:
            continue
        if s.startswith("#"):
            key, _, val = s[1:].partition(":")
            if key.strip().lower() == "units":
                declared = val.strip().lower()
            continue
        body.append(line)
    if not body:
        raise _fail(path, "empty file (no header)")
    rows = list(csv.reader(body))
    header = [h.strip() for h in rows[0]]
    tcols = [h for h in header if h.lower() in TIME_COLUMNS]
    if len(tcols) != 1:
        raise _fail(
            path, f"header needs exactly one time column named one of {TIME_COLUMNS}, got {header[:3]}…"
        )
    if len(set(header)) != len(header):
        raise _fail(path, "header has a duplicate column name")
    data = []
    for i, r in enumerate(rows[1:], start=1):
        if len(r) != len(header):
            raise _fail(path, f"row {i} has {len(r)} fields, the header has {len(header)}")
        try:
            data.append([float(x) for x in r])
        except ValueError as e:
            raise _fail(path, f"row {i}: {e}") from None
    arr = np.array(data, dtype=float).reshape(-1, len(header))
    cols = {h: arr[:, j] for j, h in enumerate(header) if h not in tcols}
    if units is not None and declared is not None and units != declared:
        raise _fail(path, f"file declares units {declared!r} but the config says {units!r}")
    return from_arrays(arr[:, header.index(tcols[0])], cols, units or declared or "rad", source=path)


def _load_npz(path: Path, units: str | None) -> Demonstration:
    with np.load(path, allow_pickle=False) as z:
        keys = set(z.files)
        if "t" not in keys:
            raise _fail(path, f"NPZ needs an array 't' (has {sorted(keys)})")
        declared = str(z["units"]) if "units" in keys else None
        if "q" in keys and "joint_names" in keys:
            q = np.asarray(z["q"], dtype=float)
            names = [str(n) for n in z["joint_names"]]
            if q.ndim != 2 or q.shape[1] != len(names):
                raise _fail(path, f"'q' has shape {q.shape} but there are {len(names)} joint names")
            cols = {n: q[:, j] for j, n in enumerate(names)}
        elif "left" in keys and "right" in keys:
            cols = {}
            for side in SIDES:
                a = np.asarray(z[side], dtype=float)
                if a.ndim != 2 or a.shape[1] != 6:
                    raise _fail(path, f"'{side}' must have shape (n, 6), not {a.shape}")
                cols.update({n: a[:, j] for j, n in enumerate(rm.joint_names(side))})
        else:
            raise _fail(path, f"NPZ needs 'q' + 'joint_names' or 'left' + 'right' (has {sorted(keys)})")
        t = np.asarray(z["t"], dtype=float)
    if units is not None and declared is not None and units != declared:
        raise _fail(path, f"file declares units {declared!r} but the config says {units!r}")
    return from_arrays(t, cols, units or declared or "rad", source=path)


def load_demonstration(path: str | Path, units: str | None = None) -> Demonstration:
    """Load and check a demonstration (``.csv`` or ``.npz``); ``units`` overrides/confirms the file's."""
    path = Path(path)
    if not path.exists():
        raise DemonstrationError(f"demonstration file not found: {path}")
    suffix = path.suffix.lower()
    if suffix == ".csv":
        return _load_csv(path, units)
    if suffix == ".npz":
        return _load_npz(path, units)
    raise _fail(path, f"unknown demonstration format {suffix!r}; use .csv or .npz")


def save_demonstration(demo: Demonstration, path: str | Path, comment: str = "") -> Path:
    """Write ``demo`` as CSV (radians, 6 decimals) or NPZ, chosen by the suffix."""
    path = Path(path)
    names = all_joint_names()
    q = np.concatenate([demo.q["left"], demo.q["right"]], axis=1)
    if path.suffix.lower() == ".npz":
        np.savez(path, t=demo.t, q=q, joint_names=np.array(names), units=np.array("rad"))
        return path
    with path.open("w", newline="") as fh:
        for line in comment.splitlines():
            fh.write(f"# {line}\n")
        fh.write("# units: rad\n")
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(["t", *names])
        for i in range(demo.t.size):
            w.writerow([f"{demo.t[i]:.4f}", *(f"{v:.6f}" for v in q[i])])
    return path
