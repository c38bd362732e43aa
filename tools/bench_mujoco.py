"""Three runs of ``hilrt bench sim --backend mujoco`` (plans ``throw`` and ``policy``) as one markdown table.

    python tools/bench_mujoco.py                                  # print the table
    python tools/bench_mujoco.py --write-docs docs/simulation.md  # replace the table between its markers

Each run is ``hilrt.bench.sim.run`` in this process (median of ``--repeats`` rollouts, hilrt interleaved with
bare MuJoCo replaying the same commands); the table gives the three runs' values, the commit and the load.
About 20 s on an idle machine.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
from pathlib import Path

BEGIN = "<!-- bench_mujoco:begin (python tools/bench_mujoco.py --write-docs docs/simulation.md) -->"
END = "<!-- bench_mujoco:end -->"
PLANS = (("throw", "the benchmark throw"), ("policy", "the demonstration throw (the DMP's x0)"))


def _commit() -> str:
    try:
        out = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, check=True
        )
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"], capture_output=True, text=True
        )
        return out.stdout.strip() + ("+dirty" if dirty.stdout.strip() else "")
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def measure(runs: int, repeats: int) -> tuple[str, list[str]]:
    from hilrt.bench.sim import run

    load0 = os.getloadavg()[0]
    rows = []
    for plan, label in PLANS:
        res = [run(repeats=repeats, plan_kind=plan, backend_name="mujoco") for _ in range(runs)]

        def col(key: str, sub: str, res=res) -> str:
            return " / ".join(f"{r[key][sub]:g}" for r in res)

        over = " / ".join(f"{r['overhead_pct_median']:g}" for r in res)
        over_cpu = " / ".join(f"{r['overhead_pct_cpu_median']:g}" for r in res)
        t = res[-1]["throw"]
        land = "no landing" if t["landing_point_m"] is None else f"{t['landing_point_m'][0]:.3f} m"
        rel = (
            "no release"
            if t["release_time_s"] is None
            else f"{t['release_time_s']:.3f} s, {t['release_speed_m_s']:.2f} m/s"
        )
        rows.append(
            f"| `{plan}`: {label} ({res[0]['hilrt']['sim_s']:.2f} s) | **{col('hilrt', 'realtime_factor_median')}** | "
            f"{col('hilrt', 'realtime_factor_cpu_median')} | {col('bare', 'realtime_factor_median')} | "
            f"{col('bare', 'realtime_factor_cpu_median')} | {col('bare_ball_untouched', 'realtime_factor_cpu_median')} | "
            f"{over} ({over_cpu} CPU) | {rel}; {land} |"
        )
    load1 = os.getloadavg()[0]
    head = (
        f"`python tools/bench_mujoco.py` = `hilrt bench sim --backend mujoco --plan P --repeats {repeats} --json` "
        f"three times per plan, commit {_commit()}, load {load0:.1f} → {load1:.1f}; each cell: the three runs' "
        "medians.\n\n"
        "| plan (simulated time) | hilrt × real time, wall | hilrt, CPU | bare MuJoCo, wall | bare, CPU | "
        "arms alone, CPU | overhead % wall (CPU) | release; landing |\n|---|---|---|---|---|---|---|---|"
    )
    return head, rows


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--runs", type=int, default=3)
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--write-docs", type=Path, default=None, help="replace the table between the markers here")
    a = p.parse_args(argv)
    head, rows = measure(a.runs, a.repeats)
    table = "\n".join([head, *rows])
    print(table)
    if a.write_docs is not None:
        text = a.write_docs.read_text()
        if BEGIN not in text or END not in text:
            print(f"{a.write_docs}: markers not found ({BEGIN} … {END})", file=sys.stderr)
            return 2
        pre, rest = text.split(BEGIN, 1)
        _, post = rest.split(END, 1)
        a.write_docs.write_text(f"{pre}{BEGIN}\n{table}\n{END}{post}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
