"""The ``hilrt`` command line.

Each subcommand lives in its own module with ``add_parser(subparsers)`` and ``main(args) -> int``; this
module only collects them and turns the errors users can cause into a message and an exit code (2 for bad
input, 3 for a capability not built yet), with a traceback only under ``--debug``.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence
from typing import TYPE_CHECKING

from hilrt import __version__

if TYPE_CHECKING:
    from hilrt.learn.episode import Parts
    from hilrt.plugins import PluginManager

# Order = order in `hilrt --help`.
COMMANDS: tuple[str, ...] = (
    "run",
    "evaluate",
    "validate",
    "plugins",
    "report",
    "monitor",
    "bus",
    "bench",
    "robot",
    "demo",
    "dxl",
    "vision",
    "version",
)


class CLIError(Exception):
    """A user-facing error: message and exit code, no traceback."""

    def __init__(self, message: str, exit_code: int = 2) -> None:
        super().__init__(message)
        self.exit_code = exit_code


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="hilrt",
        description="hilrt: learn bimanual robot skills (DMP + CMA-ES/GrouPS) in PyBullet or on Dynamixel PRO arms.",
    )
    parser.add_argument("--debug", action="store_true", help="show Python tracebacks on errors")
    parser.add_argument("-V", "--version", action="version", version=f"hilrt {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMANDS:
        module = importlib.import_module(f"hilrt.cli.cmd_{name}")
        module.add_parser(sub)
    return parser


def main(
    argv: Sequence[str] | None = None, *, manager: PluginManager | None = None, parts: Parts | None = None
) -> int:
    """Entry point of the ``hilrt`` script; returns the exit code.

    Programs that embed the CLI (tests, notebooks) inject what it runs with: ``manager`` (plugins registered
    by hand; default :meth:`PluginManager.default`) and ``parts`` (policy and runtime, e.g.
    ``hilrt.testing.fakes.PARTS``; default the real ones).
    """
    from hilrt.config import ConfigError
    from hilrt.plugins import NotBuiltError, UnknownPluginError

    parser = build_parser()
    args = parser.parse_args(argv)
    args.manager, args.parts = manager, parts
    if args.command is None:
        parser.print_help()
        return 2
    debug = bool(getattr(args, "debug", False))
    try:
        return int(args.func(args) or 0)
    except (ConfigError, UnknownPluginError, CLIError, NotBuiltError) as exc:
        if debug:
            raise
        print(f"hilrt {args.command}: error: {exc}", file=sys.stderr)
        return int(getattr(exc, "exit_code", 2))
    except KeyboardInterrupt:
        if debug:
            raise
        print(f"hilrt {args.command}: interrupted", file=sys.stderr)
        return 130


def run() -> None:
    sys.exit(main())
