"""The runtime's own cost per control tick on the virtual clock, this tree against another commit, paired.

    python tools/bench_tick.py                     # this tree only: µs per arm-tick, three plans
    python tools/bench_tick.py --against 2ba349b   # rounds alternating that commit and this tree

Null arms (``hilrt.bench.loop``'s arms that cost nothing) execute three plans through ``Runtime.execute``, a new
runtime per execution as a learning run builds one per rollout: ``tiny`` (two waypoints, three ticks per arm:
what an execution's set-up and result cost), ``throw`` (``hilrt bench sim``'s benchmark throw: 77 ticks per arm,
the clamp at work in most of them) and ``swing`` (2 s, 500 ticks per arm, the nominal grid followed). Each
figure is CPU time per arm-tick, the best of three batches. With ``--against COMMIT`` the same measurement runs
in a subprocess on that commit's ``hilrt`` and ``plugins`` (``git archive`` into a temporary directory) and on
this tree, alternately, ``--rounds`` times: on a shared machine only the paired ratios mean much.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def measure() -> dict[str, float]:
    """µs of CPU per arm-tick for each plan, in this process's ``hilrt``."""
    from hilrt.bench.loop import _NullArm
    from hilrt.bench.sim import throw_plan
    from hilrt.config.schema import RuntimeConfig
    from hilrt.runtime import Runtime, VirtualClock
    from hilrt.runtime.plans import swing_plan
    from hilrt.runtime.virtual_loop import new_event_loop
    from hilrt.types import SIDES

    loop, clock = new_event_loop(), VirtualClock()
    plans = {
        "tiny": (swing_plan(duration=0.008, dt=0.008), 300),
        "throw": (throw_plan(), 100),
        "swing": (swing_plan(duration=2.0, amplitude=0.6), 20),
    }
    out = {}
    for name, (plan, n) in plans.items():
        arms = {s: _NullArm(s, clock, plan.start(s)) for s in SIDES}

        async def one(plan=plan, arms=arms):  # type: ignore[no-untyped-def]
            for s in SIDES:
                arms[s].q = plan.start(s).copy()
            return await Runtime(arms, clock, RuntimeConfig()).execute(plan)

        for _ in range(3):
            r = loop.run_until_complete(one())
        best = []
        for _ in range(3):
            c0 = time.process_time()
            for _ in range(n):
                r = loop.run_until_complete(one())
            best.append((time.process_time() - c0) / n)
        ticks = sum(r.timing["arms"][s]["ticks"] for s in SIDES)
        out[name] = round(min(best) * 1e6 / ticks, 2)
    loop.close()
    return out


def _run_tree(tree: Path | None) -> dict[str, float]:
    """:func:`measure` in a subprocess, on ``tree``'s hilrt (None: this tree)."""
    env = dict(os.environ)
    code = (
        "import json, sys; sys.path.insert(0, %r); import bench_tick; print(json.dumps(bench_tick.measure()))"
    )
    prelude = ""
    if tree is not None:
        # The editable install's finder would import this tree's hilrt: drop it, put the other tree first.
        prelude = (
            "import sys; sys.meta_path[:] = [f for f in sys.meta_path if 'editable' not in repr(f).lower()]; "
            f"sys.path[:0] = [{str(tree)!r}, {str(tree / 'plugins')!r}]; "
        )
    cmd = [sys.executable, "-c", prelude + code % str(ROOT / "tools")]
    res = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, check=True)
    return json.loads(res.stdout.strip().splitlines()[-1])


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--against", default=None, help="a commit to compare with (paired rounds)")
    p.add_argument("--rounds", type=int, default=6)
    p.add_argument("--json", action="store_true")
    a = p.parse_args(argv)
    if a.against is None:
        res = measure()
        print(json.dumps(res) if a.json else "  ".join(f"{k} {v} µs/arm-tick" for k, v in res.items()))
        return 0
    with tempfile.TemporaryDirectory() as tmp:
        archive = subprocess.run(
            ["git", "archive", a.against, "hilrt", "plugins"], cwd=ROOT, capture_output=True, check=True
        ).stdout
        subprocess.run(["tar", "-x", "-C", tmp], input=archive, check=True)
        rounds = []
        for i in range(a.rounds):
            load = os.getloadavg()[0]
            old, new = _run_tree(Path(tmp)), _run_tree(None)
            rounds.append({"load": round(load, 2), "against": old, "this": new})
            if not a.json:
                print(f"round {i + 1} (load {load:.2f}): {a.against} {old}  this tree {new}")
    ratios = {k: [r["against"][k] / r["this"][k] for r in rounds] for k in rounds[0]["this"]}
    summary = {k: round(statistics.median(v), 2) for k, v in ratios.items()}
    if a.json:
        print(json.dumps({"against": a.against, "rounds": rounds, "median_ratio": summary}))
    else:
        print(
            "median of the paired ratios (against / this tree): "
            + ", ".join(f"{k} {v}×" for k, v in summary.items())
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
