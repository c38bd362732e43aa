"""``hilrt run CONFIG``: learn the experiment (demonstration → DMP → optimiser ↔ rollouts).

``hilrt run --resume DIR`` continues an interrupted run (Ctrl-C, kill -9, a crash) from its last finished
generation.
"""

from __future__ import annotations

import argparse
import logging
import signal
import sys
from pathlib import Path
from typing import Any

from hilrt.cli import CLIError
from hilrt.cli.common import add_config_args


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "run",
        help="run an experiment (the main job), e.g. hilrt run configs/sim_hoop.yaml",
        description="Run an experiment: fit the demonstration, then optimise the throw with rollouts on the backend. "
        "The run directory (config.yaml, rollouts.jsonl, generations.jsonl, checkpoint, best.json) is printed "
        "at the start; `hilrt report DIR` draws its figures.",
    )
    add_config_args(p, optional="not with --resume")
    p.add_argument("--seed", type=int, help="random seed (overrides the config's)")
    p.add_argument("--out", type=Path, help="run directory (default: <output.dir>/<name>-<time>)")
    p.add_argument(
        "--generations", type=int, help="optimiser iterations (overrides the config; extends a resumed run)"
    )
    p.add_argument(
        "--resume", type=Path, metavar="DIR", help="continue an interrupted run from its directory"
    )
    p.add_argument("--workers", type=int, help="evaluator workers (default: the config's, else the cores)")
    p.add_argument(
        "--init-from",
        type=Path,
        metavar="RUN_DIR",
        help="start the search from a finished run's final mean and step size (e.g. a sim run before the twin)",
    )
    p.add_argument("--gui", action="store_true", help="watch rollouts in PyBullet's window (needs a display)")
    p.add_argument(
        "--yes",
        action="store_true",
        help="answer every operator prompt (ball on the stand, first motion, failed pick) with Enter: the twin "
        "and tests; on a real robot nobody is asked",
    )
    p.add_argument(
        "--dry-run",
        action="store_true",
        help="move nothing: plan and validate the first rollouts, connect, check the present pose against "
        "home (names a joint whose direction or offset looks wrong); with --gui show the plans on the robot "
        "model in PyBullet; exit 1 if anything is wrong",
    )
    p.add_argument("-q", "--quiet", action="store_true", help="no progress display, only the summary")
    p.add_argument(
        "--listen",
        action="append",
        metavar="ENDPOINT",
        help="bus: listen here for monitors, e.g. tcp/0.0.0.0:7447 (repeatable; default bus.listen)",
    )
    p.add_argument(
        "--connect",
        action="append",
        metavar="ENDPOINT",
        help="bus: also connect to this router/peer (repeatable)",
    )
    p.set_defaults(func=main)


class _StderrHandler(logging.StreamHandler):
    """Writes to whatever ``sys.stderr`` is now (it may be replaced after the handler is made)."""

    @property  # type: ignore[override]
    def stream(self):  # type: ignore[no-untyped-def]
        return sys.stderr

    @stream.setter
    def stream(self, _value) -> None:  # type: ignore[no-untyped-def]
        pass


def _setup_logging(quiet: bool) -> None:
    logger = logging.getLogger("hilrt")
    if not any(isinstance(h, _StderrHandler) for h in logger.handlers):
        handler = _StderrHandler()
        handler.setFormatter(logging.Formatter("%(asctime)s %(levelname).1s %(message)s", "%H:%M:%S"))
        logger.addHandler(handler)
    logger.setLevel(logging.WARNING if quiet else logging.INFO)


def _publisher(cfg, run_id: str):  # type: ignore[no-untyped-def]
    """The bus publisher of the run's summaries, when the bus is enabled and built; else None."""
    if not cfg.bus.enabled:
        return None
    try:
        from hilrt.bus.run_publisher import RunPublisher  # type: ignore[import-not-found]
    except ImportError:
        return None
    try:
        return RunPublisher.open(cfg, run_id)
    except Exception as exc:  # the bus is never required for a run
        logging.getLogger("hilrt.learn").warning("bus: not publishing (%s)", exc)
        return None


def _say_how_to_watch(publisher: object) -> None:
    """One line telling the user where the run is on the bus and how to watch it."""
    bus = getattr(publisher, "bus", None)
    if bus is None:
        return
    endpoints = [e for e in getattr(bus, "endpoints", []) if e.startswith("tcp/")]
    if getattr(bus, "hub", False) and endpoints:
        connect = "" if endpoints[0] == "tcp/127.0.0.1:7447" else f" --connect {endpoints[0]}"
        print(
            f"bus: listening on {', '.join(endpoints)}; watch with: hilrt monitor{connect}", file=sys.stderr
        )
    elif endpoints:
        print(
            f"bus: joined the hub at {endpoints[0]}; watch with: hilrt monitor --connect {endpoints[0]}",
            file=sys.stderr,
        )


def _with_gui(cfg, pm):  # type: ignore[no-untyped-def]
    from hilrt.config import PluginSection

    model = pm.get("backend", cfg.backend.name).config_model
    if "gui" not in model.model_fields:
        raise CLIError(f"--gui: backend {cfg.backend.name!r} has no GUI")
    cfg.backend = PluginSection(name=cfg.backend.name, **{**cfg.backend.options, "gui": True})
    cfg.evaluator = PluginSection(name="inline")
    return cfg


def _with_yes(cfg, pm):  # type: ignore[no-untyped-def]
    """--yes: the backend answers its own operator prompts (a backend without prompts needs nothing)."""
    from hilrt.config import PluginSection

    model = pm.get("backend", cfg.backend.name).config_model
    if model is not None and "assume_yes" in model.model_fields:
        cfg.backend = PluginSection(name=cfg.backend.name, **{**cfg.backend.options, "assume_yes": True})
    return cfg


def _dry_run(cfg, pm, args: argparse.Namespace, parts) -> int:  # type: ignore[no-untyped-def]
    from hilrt.learn.dry_run import dry_run
    from hilrt.learn.episode import Parts

    report = dry_run(cfg, pm, parts or Parts())
    print(f"{cfg.name}: dry run (nothing moves)")
    for line in report.lines():
        print(line)
    if args.gui:
        _show_plans(cfg, pm, report, parts)
    print("dry run: ok" if report.ok else "dry run: problems found (see FAIL above)")
    return 0 if report.ok else 1


def _show_plans(cfg, pm, report, parts) -> None:  # type: ignore[no-untyped-def]
    """The dry run's valid plans executed on the robot model in PyBullet's window (the pybullet backend)."""
    from hilrt.config import PluginSection
    from hilrt.learn.episode import Episode, Parts, RolloutTask

    sim = cfg.model_copy(deep=True)
    sim.backend = PluginSection(name="pybullet", gui=True)
    try:
        episode = Episode.from_config(sim, pm, parts or Parts())
    except Exception as exc:
        raise CLIError(f"--gui: cannot open the robot model in PyBullet: {exc}") from None
    try:
        for i, (label, x) in enumerate(report.plan_objects):
            print(f"showing {label} on the robot model", file=sys.stderr)
            episode.run_sync(RolloutTask(i, 0, x, cfg.seed))
    finally:
        episode.close()


def _interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt(f"signal {signal.Signals(signum).name}")


def main(args: argparse.Namespace) -> int:
    from hilrt.cli.common import load_experiment, plugin_manager
    from hilrt.learn.evaluator import EvaluatorError
    from hilrt.learn.progress import Progress
    from hilrt.learn.rundir import RunDirBusy
    from hilrt.learn.runner import Runner, prepare_config
    from hilrt.motion.demonstration import DemonstrationError

    _setup_logging(args.quiet)
    for flag in ("generations", "workers", "seed"):
        v = getattr(args, flag)
        if v is not None and v < (0 if flag == "seed" else 1):
            raise CLIError(f"--{flag} must be at least {0 if flag == 'seed' else 1}; found {v}")
    for flag in ("listen", "connect"):
        for e in getattr(args, flag) or []:
            if "/" not in e:
                raise CLIError(f"--{flag} {e!r}: an endpoint looks like tcp/HOST:PORT")
    progress = Progress(quiet=args.quiet)
    parts = getattr(args, "parts", None)  # injected by hilrt.cli.main(..., parts=); None: the real ones
    if args.resume is not None:
        if (
            args.config is not None
            or args.overrides
            or args.seed is not None
            or args.out is not None
            or getattr(args, "init_from", None) is not None
        ):
            raise CLIError(
                "--resume DIR continues a run with its own config.yaml and seed; "
                "give no CONFIG, --set, --seed or --out with it (only --generations and --workers)"
            )
        if not (args.resume / "config.yaml").exists():
            raise CLIError(f"--resume {args.resume}: not a run directory (no config.yaml)")
        pm = plugin_manager(args)
        try:
            runner = Runner.resume(
                args.resume,
                generations=args.generations,
                workers=args.workers,
                manager=pm,
                progress=progress,
                parts=parts,
            )
        except RunDirBusy as exc:
            raise CLIError(str(exc)) from None
    else:
        if args.config is None:
            raise CLIError("give an experiment file (e.g. hilrt run configs/sim_hoop.yaml) or --resume DIR")
        cfg, pm = load_experiment(args)
        cfg = prepare_config(cfg, seed=args.seed, generations=args.generations, workers=args.workers)
        if getattr(args, "init_from", None) is not None:
            from hilrt.config import ConfigError
            from hilrt.learn.init_from import apply_init_from

            try:  # refuses another throw; logs a warning if the source learned another task
                cfg = apply_init_from(cfg, args.init_from, pm)
            except ConfigError as exc:
                raise CLIError(str(exc)) from None
        if getattr(args, "yes", False):
            cfg = _with_yes(cfg, pm)
        if getattr(args, "dry_run", False):
            return _dry_run(cfg, pm, args, parts)
        if args.gui:
            cfg = _with_gui(cfg, pm)
        try:
            runner = Runner.start(cfg, out=args.out, manager=pm, progress=progress, parts=parts)
        except (FileExistsError, RunDirBusy) as exc:
            raise CLIError(str(exc)) from None
    try:  # bus endpoints are per session, not part of the experiment: applied here, not in config.yaml
        if args.listen:
            runner.cfg.bus.listen = list(args.listen)
        if args.connect:
            runner.cfg.bus.connect = list(args.connect)
    except ValueError as exc:
        errors = getattr(exc, "errors", lambda: [])()
        raise CLIError(f"--listen/--connect: {errors[0]['msg'] if errors else exc}") from None
    runner.publisher = _publisher(runner.cfg, runner.run_dir.path.name)
    print(f"run directory: {runner.run_dir.path}", file=sys.stderr)
    _say_how_to_watch(runner.publisher)
    # SIGTERM ends a run like Ctrl-C: the rollout stops where it is, the backend closes its arms as
    # runtime.on_shutdown says (hold or torque off), the records so far are kept. (The default SIGTERM would
    # kill the process with the servos still following the last goal.)
    old_term = signal.signal(signal.SIGTERM, _interrupt)
    try:
        summary = runner.run()
    except KeyboardInterrupt:
        c = runner.counters
        print(
            f"hilrt run: interrupted; {c.generation} generations ({c.rollouts} rollouts) are saved in "
            f"{runner.run_dir.path}\ncontinue with: hilrt run --resume {runner.run_dir.path}",
            file=sys.stderr,
        )
        return 130
    except (EvaluatorError, RunDirBusy) as exc:
        raise CLIError(str(exc), exit_code=exc.exit_code) from None
    except DemonstrationError as exc:  # e.g. --set demonstration.path=… to a file that is not there
        raise CLIError(f"{exc} (demonstration.path is relative to the experiment file's directory)") from None
    finally:
        signal.signal(signal.SIGTERM, old_term)
        if runner.publisher is not None:
            close = getattr(runner.publisher, "close", None)
            if callable(close):
                close()
    c = summary.counters
    first = c.first_success
    print(
        f"{runner.cfg.name}: {c.generation} generations, {c.rollouts} rollouts in {summary.wall_time:.1f} s "
        f"(stopped: {summary.stop_reason})"
        + (f" ({c.redrawn} rejected draws redrawn, never run)" if c.redrawn else "")
        + f"; best cost {summary.best_cost:.4g}"
        + (
            f"; first success at generation {first['generation'] + 1} (rollout {first['rollout_id']}, "
            f"after {first['rollout_id'] + 1} rollouts)"
            if first
            else "; no success"
        )
        + f"; {c.successes} successes"
        + (
            f"; learned (the mean hits) at generation {c.learned['generation'] + 1} "
            f"(after {c.learned['rollouts']} rollouts)"
            if c.learned
            else ("; no generation's mean hit" if c.mean_rollouts else "")
        )
        + _policy_outcome(runner.run_dir.policy())
        + f"\n{summary.path}"
    )
    return 0


def _policy_outcome(policy: dict[str, Any] | None) -> str:
    """The run's deployed policy (policy.json) as the summary line reports it: what it cost when it was run.

    The final mean after the last generation is run once more and may hit where no generation's mean did, so the
    line says so instead of leaving "no generation's mean hit" as the last word."""
    if not policy or policy.get("cost") is None:
        return ""
    hit = "a hit" if policy.get("success") else "a miss"
    return f"; its policy (policy.json) costs {float(policy['cost']):.4g}, {hit}"
