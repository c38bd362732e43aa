"""``hilrt dxl``: Dynamixel PRO bus tools (servo-bus emulator on a pty, scan a bus for servos).

The commands live in the plugin that provides the ``dynamixel`` backend; this module finds it through the
plugin manager (the core never imports a plugin by name) and calls its ``cli.main(args)``.
"""

from __future__ import annotations

import argparse
import importlib
from pathlib import Path

from hilrt.cli import CLIError


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "dxl",
        help="Dynamixel PRO bus tools (emulator on a pty, scan)",
        description="Dynamixel PRO bus tools (docs/dynamixel.md)",
    )
    dsub = p.add_subparsers(dest="dxl_command", metavar="COMMAND")
    e = dsub.add_parser(
        "emulate", help="run a servo-bus emulator on a pseudo-terminal; prints its device path"
    )
    e.add_argument("--ids", default="1-6", help="servo ids, e.g. 1-6 or 1,2,5 (default 1-6)")
    e.add_argument("--return-delay", type=int, default=250, help="Return Delay Time register, 2 µs units")
    e.add_argument(
        "--duration", type=float, default=None, help="stop after this many seconds (default: Ctrl-C)"
    )
    e.add_argument(
        "--link",
        action="append",
        default=[],
        metavar="PATH",
        help="also make PATH a symlink to the pty (removed at exit); with --physics: the left bus, a second "
        "--link the right bus",
    )
    e.add_argument("--baud", type=int, default=3_000_000, help="the servos' baud rate (default 3000000)")
    e.add_argument(
        "--fault",
        action="append",
        default=[],
        metavar="SPEC",
        help="inject a fault (repeatable): drop:P crc:P short:P late:ID:MS silent:ID hwerror:ID:BIT "
        "noise:BYTES_PER_S, optionally @SECONDS after start",
    )
    e.add_argument("--seed", type=int, default=0, help="seed of the faults' random draws")
    e.add_argument(
        "--physics",
        choices=["pybullet"],
        default=None,
        help="physics mode: two buses (left, right; ids 1-6 each) whose servos are the joints of the "
        "simulated robot, with ball, stand and hoop (docs/twin.md)",
    )
    e.add_argument("--gui", action="store_true", help="with --physics: open PyBullet's window")
    e.add_argument(
        "--config", default=None, help="with --physics: experiment YAML (robot, task, backend.physics)"
    )
    s = dsub.add_parser("scan", help="ping servo ids on a bus and list model, firmware and name")
    s.add_argument("--port", help="serial device or emulator pty, e.g. /dev/ttyUSB0 (default: the config's)")
    s.add_argument(
        "--config",
        type=Path,
        metavar="CONFIG",
        help="experiment file: show its joint directions, homing offsets and home pose for --side beside "
        "each servo's present position",
    )
    s.add_argument("--side", choices=("left", "right"), default="left", help="arm of --config (default left)")
    s.add_argument(
        "--baud",
        type=int,
        default=3_000_000,
        help="bit rate (default 3000000; the emulator answers only at its own rate)",
    )
    s.add_argument("--ids", default="0-252", help="ids to ping, e.g. 1-6 (default 0-252)")
    s.add_argument("--timeout", type=float, default=0.02, help="per-ping timeout, s")
    s.add_argument("--json", action="store_true", help="machine-readable output")
    r = dsub.add_parser(
        "reboot",
        help="REBOOT servos (clears a hardware error; torque comes back off) and show their error bits",
        description="Reads each servo's Hardware Error Status, sends REBOOT, waits, reads it again. "
        "Fix the cause (load, heat, supply) first: a servo in hardware error has dropped its torque.",
    )
    r.add_argument("--port", required=True, help="serial device or emulator pty")
    r.add_argument("--ids", required=True, help="servo ids, e.g. 3 or 1-6")
    r.add_argument("--baud", type=int, default=3_000_000, help="bit rate (default 3000000)")
    r.add_argument("--wait", type=float, default=0.5, help="seconds to let the servos boot (default 0.5)")
    r.add_argument("--timeout", type=float, default=0.1, help="per-request timeout, s")
    r.add_argument("--json", action="store_true", help="machine-readable output")
    p.set_defaults(func=main, dxl_parser=p)


def parse_ids(text: str) -> list[int]:
    """``"1-6"``, ``"1,3,5"`` or a mix → sorted distinct ids in 0..252; :class:`CLIError` otherwise."""
    ids: set[int] = set()
    try:
        for part in text.split(","):
            a, _, b = part.strip().partition("-")
            lo, hi = int(a), int(b or a)
            ids.update(range(lo, hi + 1))
    except ValueError:
        raise CLIError(f"--ids {text!r}: use ranges and lists like 1-6 or 1,2,5") from None
    if not ids or min(ids) < 0 or max(ids) > 252:
        raise CLIError(f"--ids {text!r}: ids are 0..252")
    return sorted(ids)


def main(args: argparse.Namespace) -> int:
    if not getattr(args, "dxl_command", None):
        args.dxl_parser.print_help()
        return 2
    from hilrt.plugins import PluginManager

    pm = PluginManager.default()
    infos = [i for i in pm.infos(["backend"]) if i.spec.name == "dynamixel"]
    if not infos:
        raise CLIError("`hilrt dxl` needs the dynamixel backend plugin, which is not installed", exit_code=3)
    info = infos[0]
    if not info.spec.available:
        raise CLIError(f"`hilrt dxl`: the dynamixel plugin is not built yet: {info.spec.status}", exit_code=3)
    module = importlib.import_module(info.module.split(".")[0] + ".cli")
    args.ids_list = parse_ids(args.ids)
    return int(module.main(args))
