"""``hilrt demo record CONFIG --out demo.csv [--duration S]`` and ``hilrt demo show demo.csv``.

``record``: kinesthetic teaching (seed §5.2) on the config's backend (:mod:`hilrt.learn.teach`): asks, turns
the torque off on both arms, counts down, reads both buses at the control rate with a live joint display until
``--duration`` or Enter, turns the torque back on where the arms are, and saves a demonstration the loader
reads (CSV or NPZ by the suffix; radians, seconds, the twelve joint names). A recording the loader's checks
refuse is still written, beside, as ``<out>.rejected.csv``.

``show``: the seed's fig. 15 for a demonstration: per throwing joint and arm the recording and its DMP
reproduction, and the fit error (:mod:`hilrt.motion.demo_fit`); ``--out PNG``.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import sys
from pathlib import Path

from hilrt.cli import CLIError
from hilrt.cli.common import add_config_args


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "demo",
        help="record a demonstration by moving the arms (kinesthetic teaching); show its DMP fit",
        description="Demonstrations (seed §5.2): record by hand on the robot or the emulator; show the DMP fit.",
    )
    ds = p.add_subparsers(dest="demo_command", metavar="COMMAND")
    r = ds.add_parser("record", help="record both arms while people move them (torque off)")
    add_config_args(r)
    r.add_argument(
        "--out", type=Path, required=True, metavar="FILE", help="demonstration to write (.csv or .npz)"
    )
    r.add_argument("--duration", type=float, metavar="S", help="stop after S seconds (default: on Enter)")
    r.add_argument(
        "--countdown", type=float, default=3.0, metavar="S", help="s between torque off and recording"
    )
    r.add_argument("--margin", type=float, default=0.25, metavar="S", help="still time kept at each end, s")
    r.add_argument("--yes", action="store_true", help="answer the prompts with Enter (emulator, tests)")
    r.add_argument("--force", action="store_true", help="overwrite --out")
    s = ds.add_parser("show", help="recorded vs DMP per throwing joint (seed fig. 15) and the fit error")
    s.add_argument("demo", type=Path, metavar="DEMO", help="demonstration file (.csv or .npz)")
    s.add_argument("--config", type=Path, metavar="CONFIG", help="take robot/policy from this experiment")
    s.add_argument("--out", type=Path, metavar="PNG", help="write the figure here (default DEMO.fit.png)")
    s.add_argument("--json", action="store_true", help="the fit errors as JSON")
    p.set_defaults(func=main, _demo_parser=p)


def _record(args: argparse.Namespace) -> int:
    from hilrt.cli.cmd_run import _with_yes
    from hilrt.cli.common import load_experiment
    from hilrt.learn.operator import Operator
    from hilrt.learn.teach import TeachingCancelled, record
    from hilrt.motion.demonstration import DemonstrationError, from_arrays, save_demonstration

    if args.out.exists() and not args.force:
        raise CLIError(f"--out {args.out} exists (give --force to overwrite)")
    if args.out.suffix.lower() not in (".csv", ".npz"):
        raise CLIError(f"--out {args.out}: use a .csv or .npz file")
    if args.duration is not None and not 0 < args.duration <= 600:
        raise CLIError(f"--duration must be in (0, 600] s; found {args.duration}")
    if args.countdown < 0:
        raise CLIError(f"--countdown must be ≥ 0; found {args.countdown}")
    cfg, pm = load_experiment(args)
    if args.yes:
        cfg = _with_yes(cfg, pm)
    backend = pm.create("backend", cfg.backend.name, cfg.backend.options, experiment=cfg, seed=cfg.seed)
    own_operator = None
    try:
        operator = getattr(backend, "operator", None)
        if operator is None:
            operator = own_operator = Operator(cfg.robot.name, yes=args.yes)
        try:
            rec = asyncio.run(
                record(
                    backend, operator, duration=args.duration, countdown=args.countdown, margin=args.margin
                )
            )
        except TeachingCancelled as exc:
            print(f"hilrt demo record: {exc}; nothing recorded", file=sys.stderr)
            return 1
    finally:
        if own_operator is not None:
            own_operator.close()
        backend.close()
    for f in rec.faults[:5]:
        print(f"hilrt demo record: fault during the recording: {f}", file=sys.stderr)
    if rec.t.size < 5 or rec.t[-1] <= 0:
        raise CLIError(f"only {rec.t.size} readings were taken: nothing to save", 1)
    read_rate = (rec.t.size - 1) / rec.t[-1]
    comment = (
        f"hilrt demonstration: recorded by hand (hilrt demo record {args.config}), backend {cfg.backend.name}\n"
        f"{rec.t.size} readings over {rec.t[-1]:.2f} s ({read_rate:.0f} Hz, largest gap {rec.max_gap * 1000:.1f} ms), "
        f"resampled to {cfg.runtime.rate_hz:g} Hz; stopped by {rec.stopped_by}"
    )
    print(
        f"hilrt demo record: {rec.t.size} readings at {read_rate:.0f} Hz (largest gap {rec.max_gap * 1000:.1f} ms)",
        file=sys.stderr,
    )
    rec = rec.resampled(cfg.runtime.rate_hz)
    try:
        demo = from_arrays(rec.t, rec.columns(), "rad", source=args.out)
    except DemonstrationError as exc:
        from hilrt.motion.demonstration import Demonstration

        raw = Demonstration(t=rec.t, q=rec.q, source=None)
        rejected = args.out.with_suffix(".rejected.csv")
        save_demonstration(raw, rejected, comment + f"\nREJECTED: {exc}")
        raise CLIError(f"the recording is not a usable demonstration: {exc}; kept as {rejected}", 1) from None
    save_demonstration(demo, args.out, comment)
    print(
        f"wrote {args.out}: {demo.t.size} samples, {demo.duration:.2f} s at {demo.rate:.0f} Hz "
        f"(stopped by {rec.stopped_by}); check the fit with: hilrt demo show {args.out}"
    )
    return 0


def _show(args: argparse.Namespace) -> int:
    from hilrt.config import ExperimentConfig, load_config
    from hilrt.learn.demo_figure import fig_demo_fit
    from hilrt.motion.demo_fit import demo_fit
    from hilrt.motion.demonstration import DemonstrationError, load_demonstration
    from hilrt.motion.policy import ThrowPolicy

    cfg = load_config(args.config) if args.config is not None else ExperimentConfig(name="demo")
    try:
        demo = load_demonstration(args.demo, units=None)
        policy = ThrowPolicy.from_config(cfg, demo=demo)
    except (DemonstrationError, ValueError) as exc:
        raise CLIError(str(exc)) from None
    fit = demo_fit(policy, demo)
    out = args.out or args.demo.with_suffix(".fit.png")
    fig_demo_fit(fit, out, title=f"{args.demo.name}: recorded vs DMP ({cfg.policy.n_basis} basis functions)")
    if args.json:
        print(
            json.dumps(
                {
                    "demo": str(args.demo),
                    "figure": str(out),
                    "n_basis": cfg.policy.n_basis,
                    "errors": [{"joint": e.name, "rms": e.rms, "max": e.max} for e in fit.errors],
                }
            )
        )
        return 0
    print(f"{args.demo}: {demo.t.size} samples, {demo.duration:.2f} s at {demo.rate:.0f} Hz; DMP fit at x0:")
    for e in fit.errors:
        print(f"  {e.name:14s} RMS {e.rms * 1000:7.2f} mrad   max {e.max * 1000:7.2f} mrad")
    print(f"figure: {out}")
    return 0


def main(args: argparse.Namespace) -> int:
    cmd = getattr(args, "demo_command", None)
    if cmd == "record":
        return _record(args)
    if cmd == "show":
        return _show(args)
    args._demo_parser.print_help()
    return 2
