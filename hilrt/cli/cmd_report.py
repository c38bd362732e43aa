"""``hilrt report``: write the seed's figures and an index.html for a run directory, or compare runs."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from hilrt.cli import CLIError


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "report",
        help="write the seed's figures and an index.html for a run directory (or --compare several runs)",
        description="Write the seed's figures (fitness, joint start delays, DMP trajectories, pan KDE, per-arm "
        "variation) as PNG and an index.html into DIR/report/, or with --compare overlay the fitness curves "
        "(median and spread over seeds) of several runs.",
    )
    p.add_argument("dirs", nargs="+", type=Path, metavar="DIR", help="run directory (several with --compare)")
    p.add_argument("--compare", action="store_true", help="overlay the fitness curves of the runs DIR...")
    p.add_argument(
        "--rerun",
        action="store_true",
        help="write DIR/report/run.rrd for rerun: robot, planned waypoints, landing points, hoop, fitness",
    )
    p.add_argument(
        "--out", type=Path, help="where to write (default: DIR/report, or ./compare with --compare)"
    )
    p.set_defaults(func=main)


def _policy(run_dir: Path, parts):  # type: ignore[no-untyped-def]
    """The run's policy, for the DMP figure; None (with the reason on stderr) when it cannot be built.
    ``parts``: injected by ``hilrt.cli.main(..., parts=)``; None for the real policy."""
    from hilrt.config import load_config
    from hilrt.learn.episode import Parts

    parts = parts or Parts()
    try:
        return parts.policy(load_config(run_dir / "config.yaml"))
    except Exception as exc:
        print(f"hilrt report: no DMP trajectory figure: {exc}", file=sys.stderr)
        return None


def main(args: argparse.Namespace) -> int:
    from hilrt.learn import report

    for d in args.dirs:
        if not (d / "config.yaml").exists() or not (d / "generations.jsonl").exists():
            raise CLIError(
                f"{d}: not a run directory with finished generations (no config.yaml / generations.jsonl)"
            )
    if args.rerun:
        if args.compare or len(args.dirs) != 1:
            raise CLIError("--rerun takes one run directory (not --compare)")
        return _rerun(args.dirs[0], args.out, getattr(args, "parts", None))
    if args.compare:
        index, figures = report.compare(args.dirs, args.out or Path("compare"))
    else:
        if len(args.dirs) != 1:
            raise CLIError("give one run directory, or --compare DIR DIR ...")
        index, figures, notes = report.report(
            args.dirs[0], args.out, policy=_policy(args.dirs[0], getattr(args, "parts", None))
        )
        for n in notes:
            print(f"hilrt report: {n}", file=sys.stderr)
    for f in figures:
        print(f)
    print(index)
    return 0


def _rerun(run_dir: Path, out: Path | None, parts) -> int:  # type: ignore[no-untyped-def]
    from hilrt.config import load_config
    from hilrt.viz.rerun_view import RerunView, log_run_dir

    out = out or run_dir / "report"
    out.mkdir(parents=True, exist_ok=True)
    path = out / "run.rrd"
    robot = load_config(run_dir / "config.yaml").robot
    with RerunView.to_file(path, robot, name=run_dir.name) as view:
        counts = log_run_dir(view, run_dir, policy=_policy(run_dir, parts))
    print(
        f"{counts['generations']} generations, {counts['rollouts']} rollouts → {path} (open with `rerun {path}`)"
    )
    return 0
