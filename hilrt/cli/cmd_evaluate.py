"""``hilrt evaluate CONFIG (--run DIR [--which mean|best] | --params FILE | --demo)``: replay one policy N times.

Runs on the experiment's backend (simulation, twin or robot) through its evaluator; ``--perturb`` draws the
experiment's ``perturb:`` amounts per repeat. ``--json`` prints ``{"repeats": [{"cost", "success", "executed",
…}], "success_rate", "cost_median", …}``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from hilrt.cli import CLIError
from hilrt.cli.common import add_config_args, load_experiment


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "evaluate",
        help="replay a run's policy (final mean or best) N times, e.g. hilrt evaluate CONFIG --run DIR --repeats 20 --perturb",
        description="Replay one parameter vector on the experiment's backend: a run's final mean (the deployed "
        "policy, policy.json), its best rollout (best.json), a JSON file with 'x' or 'params', or the demonstration. "
        "Each repeat has its own seed; --perturb draws the experiment's perturb: amounts per repeat.",
    )
    add_config_args(p)
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--run", type=Path, metavar="RUN_DIR", help="a run directory (hilrt run)")
    src.add_argument(
        "--params", type=Path, metavar="FILE", help="JSON: {'x': [...]} or {'params': {...}} or a list"
    )
    src.add_argument("--demo", action="store_true", help="the demonstration itself (the codec's x0)")
    p.add_argument(
        "--which",
        choices=("mean", "best"),
        default="mean",
        help="with --run: the final mean (default) or the best rollout",
    )
    p.add_argument("--repeats", type=int, default=1, help="how many times (default 1)")
    p.add_argument(
        "--perturb", action="store_true", help="perturb every repeat (the experiment's perturb: amounts)"
    )
    p.add_argument("--seed", type=int, help="seed of the repeats (default: the experiment's)")
    p.add_argument("--workers", type=int, help="evaluator workers (default: the experiment's)")
    p.add_argument("--json", action="store_true", help="print the result as JSON on stdout")
    p.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    from hilrt.learn.episode import Parts
    from hilrt.learn.evaluator import EvaluatorError
    from hilrt.learn.replay import replay, vector_from
    from hilrt.learn.runner import prepare_config

    if args.repeats < 1:
        raise CLIError("--repeats must be at least 1")
    if args.which != "mean" and args.run is None:
        raise CLIError("--which goes with --run")
    cfg, pm = load_experiment(args)
    cfg = prepare_config(cfg)
    parts = getattr(args, "parts", None) or Parts()  # injected by hilrt.cli.main(..., parts=)
    policy = parts.policy(cfg)
    if args.demo:
        x, what = policy.x0, "the demonstration"
    else:
        x, what = vector_from(policy, run=args.run, which=args.which, params=args.params)
        if args.run is not None:
            from hilrt.learn.replay import run_vector
            from hilrt.learn.transfer import check_transfer

            # the same throw here as in the run that learned it (not another demonstration's), else refused
            check_transfer(args.run, cfg, run_vector(args.run, args.which), x, what="evaluate --run")
    try:
        out = replay(
            cfg,
            x,
            repeats=args.repeats,
            perturb=args.perturb,
            seed=args.seed,
            manager=pm,
            parts=parts,
            workers=args.workers,
        )
    except EvaluatorError as exc:
        raise CLIError(str(exc), exit_code=exc.exit_code) from None
    out["source"] = what
    if args.json:
        print(json.dumps(out))
        return 0
    print(f"{cfg.name}: {what}, {args.repeats} repeat(s){' perturbed' if args.perturb else ''}")
    for r in out["repeats"]:
        state = "hit " if r["success"] else ("miss" if r["executed"] else "FAIL")
        why = r["failure"] or r["violation"] or ""
        cost = "–" if r["cost"] is None else f"{r['cost']:.4f}"
        print(f"  {r['repeat']:3d}  seed {r['seed']:10d}  {state}  cost {cost}  {why}")
    med = out["cost_median"]
    print(
        f"success rate {out['success_rate']:.0%} ({out['successes']}/{args.repeats}), executed "
        f"{out['executed']}/{args.repeats}, median cost {'–' if med is None else f'{med:.4f}'}",
        file=sys.stdout,
    )
    return 0
