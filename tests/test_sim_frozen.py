"""The physics freeze: a fixed set of learning rollouts gives the same costs, trails and landings to the bit.

Speed work on the simulated rollout (the PyBullet backend, the runtime's hot path, the evaluators) must not
change what a rollout computes: the learning results of docs/results.md are run at a fixed code. This test runs
the rollouts of :func:`reference_rollouts` — ``configs/sim_hoop.yaml``, the policy's x0 and x0 + 0.3·N(0, 1)
(seeded), a third of them perturbed (``perturb:``), and a learned policy that scores (``learned_x`` in the file:
the deployed policy of a session-1 hoop run), plain and perturbed — on one backend and compares them with
``tests/data/sim_frozen.json``, written at the commit named there. A lever that changes the physics must be
opt-in (off by default), so the defaults keep passing this. Regenerate (only for a physics change that is
meant to change every rollout, announced to everyone who runs experiments)::

    python tests/test_sim_frozen.py --write RUN_DIR/policy.json

The stored values are those of this machine's PyBullet and numpy builds (``build`` in the file); another
build may differ in the last bits, which this test then reports.
"""

from __future__ import annotations

import hashlib
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
REFERENCE = ROOT / "tests" / "data" / "sim_frozen.json"
N_PLAIN, N_PERTURBED = 6, 3
PINNED = [
    "perturb.ball_offset=0.003",
    "perturb.servo_gain=0.1",
    "perturb.latency=0.008",
    "perturb.contact=0.1",
    "perturb.camera_noise=0.0",
]


def _digest(*arrays: Any) -> str:
    h = hashlib.sha256()
    for a in arrays:
        h.update(np.ascontiguousarray(a, dtype=float).tobytes())
    return h.hexdigest()[:20]


def _hex(v: Any) -> Any:
    return None if v is None else [float(x).hex() for x in np.asarray(v, dtype=float).ravel()]


def reference_rollouts(
    learned_x: list[float], n_plain: int = N_PLAIN, n_perturbed: int = N_PERTURBED
) -> dict[str, dict[str, Any]]:
    """Run the reference rollouts on one inline backend; per rollout id: cost, reward parts and landing as
    float hex strings, success, the trail's length and a digest of its t, xyz and velocity."""
    from hilrt.config import load_config
    from hilrt.learn.episode import Episode, make_tasks
    from hilrt.learn.runner import prepare_config
    from hilrt.runtime import virtual_loop

    # The perturbation amounts of the reference pinned here: the config's learning settings may change (the freeze
    # allows it), the physics of these rollouts may not.
    cfg = prepare_config(load_config(ROOT / "configs" / "sim_hoop.yaml", PINNED))
    cfg.bus.enabled = False
    episode = Episode.from_config(cfg)
    loop = virtual_loop.new_event_loop()
    try:
        pol = episode.policy
        x0, lo, hi = (np.asarray(v, dtype=float) for v in (pol.x0, pol.lower, pol.upper))
        rng = np.random.default_rng(0)
        x = np.clip(x0 + 0.3 * rng.standard_normal((n_plain, x0.size)), lo, hi)
        x[0] = x0
        learned = np.asarray(learned_x, dtype=float)[None, :]
        n = n_plain + n_perturbed
        tasks = [
            *make_tasks(cfg.seed, 0, 0, x),
            *make_tasks(cfg.seed, 1, n_plain, x[:n_perturbed], perturb=True),
            *make_tasks(cfg.seed, 2, n, learned),
            *make_tasks(cfg.seed, 2, n + 1, learned, perturb=True),
        ]
        out: dict[str, dict[str, Any]] = {}
        for task in tasks:
            r = episode.run_sync(task, loop)
            tr = r.trail
            out[str(task.rollout_id)] = {
                "cost": float(r.cost).hex(),
                "success": bool(r.success),
                "parts": {k: float(v).hex() for k, v in sorted(r.reward_parts.items())},
                "landing": None if tr is None else _hex(tr.landing_point),
                "samples": None if tr is None else len(tr.t),
                "trail": None if tr is None else _digest(tr.t, tr.xyz, tr.velocity),
            }
        return out
    finally:
        loop.close()
        episode.close()


def _build() -> str:
    from importlib.metadata import version

    return f"pybullet {version('pybullet')}, numpy {np.__version__}, python {sys.version.split()[0]}"


def test_the_reference_rollouts_are_bit_identical():
    ref = json.loads(REFERENCE.read_text())
    got = reference_rollouts(ref["learned_x"])
    differ = {k: (ref["rollouts"].get(k), v) for k, v in got.items() if ref["rollouts"].get(k) != v}
    if differ:
        detail = "; ".join(
            f"rollout {k}: cost {float.fromhex(a['cost']) if a else None!r} -> {float.fromhex(b['cost'])!r}"
            f"{'' if a and a['cost'] == b['cost'] else ' (cost differs)'}"
            for k, (a, b) in differ.items()
        )
        msg = f"{len(differ)} of {len(got)} reference rollouts changed ({detail}); reference: {ref['commit']}"
        if ref.get("build") != _build():
            pytest.fail(f"{msg}; note the reference was made with {ref.get('build')}, this is {_build()}")
        pytest.fail(msg)
    # The set is a real check: it has throws that release, land and miss, and perturbed ones that differ.
    assert sum(v["landing"] is not None for v in got.values()) >= 4
    assert len({v["cost"] for v in got.values()}) == len(got)
    assert any(v["success"] for v in got.values())


if __name__ == "__main__":
    if len(sys.argv) != 3 or sys.argv[1] != "--write":
        sys.exit("usage: python tests/test_sim_frozen.py --write POLICY_JSON (a run's policy.json that hits)")
    import subprocess

    commit = subprocess.run(
        ["git", "-C", str(ROOT), "describe", "--always", "--dirty"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout.strip()
    REFERENCE.parent.mkdir(parents=True, exist_ok=True)
    x = json.loads(Path(sys.argv[2]).read_text())["x"]
    data = {"commit": commit, "build": _build(), "learned_x": x, "rollouts": reference_rollouts(x)}
    REFERENCE.write_text(json.dumps(data, indent=1) + "\n")
    print(f"wrote {REFERENCE} ({len(data['rollouts'])} rollouts at {commit})")
