"""``hilrt dxl emulate`` and ``hilrt dxl scan`` (the core's :mod:`hilrt.cli.cmd_dxl` parses the arguments)."""

from __future__ import annotations

import argparse
import asyncio
import json
import signal
import threading

from hilrt.cli import CLIError
from hilrt_dynamixel import control_table as ct
from hilrt_dynamixel.driver import BusError, DynamixelBus
from hilrt_dynamixel.emulator import ServoBusEmulator


def emulate_physics(args: argparse.Namespace) -> int:
    """``hilrt dxl emulate --physics pybullet``: the twin in this process (prints its paths as JSON)."""
    from pathlib import Path

    from hilrt.config import ConfigError, ExperimentConfig, load_config
    from hilrt_dynamixel import physics

    if len(args.link) > 2:
        raise CLIError("--link: at most two (the left bus, then the right bus)")
    if args.ids != "1-6":
        raise CLIError("--physics: the twin's buses have ids 1-6 (one per joint); --ids does not apply")
    for path in args.link:
        if Path(path).exists() and not Path(path).is_symlink():
            raise CLIError(f"--link {path}: exists and is not a symlink")
    if args.config:
        try:
            cfg = load_config(args.config)
        except (ConfigError, OSError) as exc:
            raise CLIError(str(exc)) from None
        path = args.config
    else:
        cfg = ExperimentConfig(name="twin")
        path = None
    argv = ["--experiment", path or "-", "--return-delay", str(args.return_delay)]
    for link in args.link:
        argv += ["--link", link]
    if args.gui:
        argv.append("--gui")
    if args.duration is not None:
        argv += ["--duration", str(args.duration)]
    return physics.main(argv, experiment=cfg)


def emulate(args: argparse.Namespace) -> int:
    if getattr(args, "physics", None):
        return emulate_physics(args)
    if getattr(args, "link", None) or getattr(args, "gui", False):
        raise CLIError("--link and --gui need --physics pybullet")
    ids = args.ids_list
    models = [ct.MANIPULATOR_H_MODELS[(i - 1) % 6] if i >= 1 else ct.MANIPULATOR_H_MODELS[0] for i in ids]
    done = threading.Event()
    with ServoBusEmulator(ids, models, return_delay=args.return_delay) as emu:
        print(emu.path, flush=True)
        names = ", ".join(f"{i}:{ct.model_info(m).name}" for i, m in zip(ids, models, strict=True))
        print(f"# emulating {len(ids)} servo(s) ({names}); Ctrl-C to stop", flush=True)
        old = signal.signal(signal.SIGTERM, lambda *_: done.set())
        try:
            done.wait(args.duration)
        except KeyboardInterrupt:
            pass
        finally:
            signal.signal(signal.SIGTERM, old)
        print(f"# {emu.packets} packets, {emu.replies} replies, {emu.crc_errors} bad CRC", flush=True)
    return 0


async def _scan(args: argparse.Namespace) -> list[dict[str, object]]:
    bus = DynamixelBus(args.port, args.baud, timeout=args.timeout, retries=0)
    try:
        await bus.open()
    except BusError as exc:
        raise CLIError(str(exc)) from None
    found = []
    try:
        for i in args.ids_list:
            r = await bus.ping(i, timeout=args.timeout, retries=0)
            if r is not None:
                model, fw = r
                try:
                    name = ct.model_info(model).name
                except ct.UnknownModelError:
                    name = "unsupported"
                found.append({"id": i, "model": model, "firmware": fw, "name": name})
    finally:
        await bus.close()
    return found


def scan(args: argparse.Namespace) -> int:
    if args.baud not in ct.BAUD_RATES.values():
        rates = ", ".join(str(r) for r in ct.BAUD_RATES.values())
        raise CLIError(f"--baud {args.baud} is not a Dynamixel PRO rate; use one of {rates}")
    found = asyncio.run(_scan(args))
    if args.json:
        print(json.dumps({"port": args.port, "servos": found}))
    else:
        for s in found:
            print(f"id {s['id']:3d}  model {s['model']:5d}  firmware {s['firmware']:3d}  {s['name']}")
        print(f"{len(found)} servo(s) on {args.port}")
    return 0 if found else 1


def main(args: argparse.Namespace) -> int:
    if args.dxl_command == "emulate":
        return emulate(args)
    return scan(args)
