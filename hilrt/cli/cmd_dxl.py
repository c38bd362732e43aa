"""``hilrt dxl``: Dynamixel PRO bus tools (scan, emulator)"""

from __future__ import annotations

import argparse

from hilrt.cli import CLIError


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "dxl",
        help="Dynamixel PRO bus tools (scan, emulator) [not built yet]",
        description="Dynamixel PRO bus tools (scan, emulator)",
    )
    p.add_argument("rest", nargs=argparse.REMAINDER, help=argparse.SUPPRESS)
    p.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    raise CLIError("`hilrt dxl` is not built yet (tracked in issue #8)", exit_code=3)
