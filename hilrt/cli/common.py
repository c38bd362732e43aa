"""Helpers shared by the subcommands: loading an experiment with its plugins, console output."""

from __future__ import annotations

import argparse
from pathlib import Path

from hilrt.config import ExperimentConfig, load_config, resolve_plugins
from hilrt.plugins import PluginManager


def add_config_args(p: argparse.ArgumentParser, *, optional: str | None = None) -> None:
    """CONFIG and repeated ``--set KEY=VALUE``.

    ``optional``: CONFIG may be left out, and the help says when, e.g. ``"not with --resume"``.
    """
    what = "experiment file (YAML), e.g. configs/sim_hoop.yaml"
    if optional is None:
        p.add_argument("config", type=Path, metavar="CONFIG", help=what)
    else:
        p.add_argument("config", type=Path, metavar="CONFIG", nargs="?", help=f"{what} ({optional})")
    p.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a field, e.g. --set optimizer.sigma0=0.5 (repeatable; VALUE is YAML)",
    )


def plugin_manager(args: argparse.Namespace) -> PluginManager:
    """The manager given to :func:`hilrt.cli.main`, else the process-wide default."""
    return getattr(args, "manager", None) or PluginManager.default()


def load_experiment(args: argparse.Namespace) -> tuple[ExperimentConfig, PluginManager]:
    """Load the experiment and check every plugin it names; errors are ConfigError (exit 2)."""
    cfg = load_config(args.config, args.overrides)
    pm = plugin_manager(args)
    resolve_plugins(cfg, pm)
    return cfg, pm
