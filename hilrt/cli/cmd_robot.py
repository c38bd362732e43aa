"""``hilrt robot``: robot model tools.

``hilrt robot urdf --out FILE`` writes the dual-arm Manipulator-H URDF (:mod:`hilrt.motion.urdf`) for other
tools (RViz, other simulators). The mounting comes from ``--config`` (its ``robot`` section) or the defaults,
overridden by ``--arm-spacing`` / ``--shoulder-height`` / ``--base-height``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from hilrt.cli import CLIError


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "robot",
        help="robot model tools (hilrt robot urdf --out FILE)",
        description="Robot model tools.",
    )
    rs = p.add_subparsers(dest="robot_command", metavar="TOOL")
    u = rs.add_parser(
        "urdf",
        help="write the dual-arm Manipulator-H URDF",
        description="Write the dual-arm Manipulator-H URDF (inertias about the COM: in PyBullet load it with "
        "URDF_USE_INERTIA_FROM_FILE).",
    )
    u.add_argument("--out", required=True, metavar="FILE", help="where to write it ('-' for stdout)")
    u.add_argument("--config", type=Path, metavar="CONFIG", help="take the robot section of this experiment")
    u.add_argument("--arm-spacing", type=float, metavar="M", help="distance between the arms' bases, m")
    u.add_argument("--shoulder-height", type=float, metavar="M", help="shoulder axis above the floor, m")
    u.add_argument("--base-height", type=float, metavar="M", help="arms' base faces above the floor, m")
    u.add_argument("--name", help="robot name in the file (default: robot.name)")
    p.set_defaults(func=main, _robot_parser=p)


def main(args: argparse.Namespace) -> int:
    if getattr(args, "robot_command", None) != "urdf":
        args._robot_parser.print_help()
        return 2
    from pydantic import ValidationError

    from hilrt.config import RobotConfig, load_config
    from hilrt.motion.urdf import urdf_from_config

    robot = load_config(args.config).robot if args.config is not None else RobotConfig()
    changes = {
        k: v
        for k, v in (
            ("arm_spacing", args.arm_spacing),
            ("shoulder_height", args.shoulder_height),
            ("base_height", args.base_height),
            ("name", args.name),
        )
        if v is not None
    }
    try:
        robot = RobotConfig.model_validate(robot.model_dump() | changes)
        text = urdf_from_config(robot)
    except (ValidationError, ValueError) as exc:
        first = exc.errors()[0] if isinstance(exc, ValidationError) else None
        msg = f"robot.{first['loc'][0]}: {first['msg']}" if first else str(exc)
        raise CLIError(f"cannot write the URDF: {msg}", exit_code=2) from None
    if args.out == "-":
        sys.stdout.write(text)
        return 0
    out = Path(args.out)
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(text)
    except OSError as exc:
        raise CLIError(f"cannot write {out}: {exc.strerror or exc}", exit_code=2) from None
    print(
        f"wrote {out} (arm_spacing {robot.arm_spacing} m, shoulders at {robot.shoulder_height} m)",
        file=sys.stderr,
    )
    return 0
