"""``hilrt dxl emulate`` and ``hilrt dxl scan`` (the core's :mod:`hilrt.cli.cmd_dxl` parses the arguments)."""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import signal
import threading

from hilrt.cli import CLIError
from hilrt_dynamixel import control_table as ct
from hilrt_dynamixel import protocol as pr
from hilrt_dynamixel.driver import BusError, DynamixelBus
from hilrt_dynamixel.emulator import ServoBusEmulator
from hilrt_dynamixel.faults import FaultSpecError, parse_faults


def _check_baud(baud: int) -> None:
    if baud not in ct.BAUD_RATES.values():
        rates = ", ".join(str(r) for r in ct.BAUD_RATES.values())
        raise CLIError(f"--baud {baud} is not a Dynamixel PRO rate; use one of {rates}")


def _make_link(link: str, target: str) -> None:
    if os.path.lexists(link):
        if not os.path.islink(link):
            raise CLIError(f"--link {link}: exists and is not a symlink; not replacing it")
        os.unlink(link)  # a stale link of an emulator that is gone
    try:
        os.symlink(target, link)
    except OSError as exc:
        raise CLIError(f"--link {link}: {exc.strerror}") from None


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
    argv = ["--experiment", path or "-", "--return-delay", str(args.return_delay), "--baud", str(args.baud)]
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
    if getattr(args, "gui", False):
        raise CLIError("--gui needs --physics pybullet")
    links = list(getattr(args, "link", None) or [])
    if len(links) > 1:
        raise CLIError("--link: one bus, one link (two only with --physics pybullet: left, right)")
    args.link = links[0] if links else None
    ids = args.ids_list
    _check_baud(args.baud)
    try:
        faults = parse_faults(args.fault)
    except FaultSpecError as exc:
        raise CLIError(str(exc)) from None
    models = [ct.MANIPULATOR_H_MODELS[(i - 1) % 6] if i >= 1 else ct.MANIPULATOR_H_MODELS[0] for i in ids]
    done = threading.Event()
    emu = ServoBusEmulator(
        ids, models, return_delay=args.return_delay, baud=args.baud, faults=faults, seed=args.seed
    )
    with emu:
        if args.link:
            try:
                _make_link(args.link, emu.path)
            except CLIError:
                emu.stop()
                raise
        print(args.link or emu.path, flush=True)
        names = ", ".join(f"{i}:{ct.model_info(m).name}" for i, m in zip(ids, models, strict=True))
        extra = f"; faults {', '.join(map(str, faults))}" if faults else ""
        print(
            f"# emulating {len(ids)} servo(s) ({names}) at {args.baud} bps on {emu.path}{extra}; Ctrl-C to stop",
            flush=True,
        )
        old = signal.signal(signal.SIGTERM, lambda *_: done.set())
        try:
            done.wait(args.duration)
        except KeyboardInterrupt:
            pass
        finally:
            signal.signal(signal.SIGTERM, old)
            if args.link and os.path.islink(args.link) and os.readlink(args.link) == emu.path:
                os.unlink(args.link)
        print(
            f"# {emu.packets} packets, {emu.replies} replies, {emu.crc_errors} bad CRC, "
            f"{emu.unstuffed} unstuffed, {emu.baud_mismatches} at a wrong baud, {emu.collisions} collisions",
            flush=True,
        )
    return 0


def _side_options(args: argparse.Namespace):  # type: ignore[no-untyped-def]
    """(backend options, this side's options) of ``--config``, or (None, None)."""
    if getattr(args, "config", None) is None:
        return None, None
    from pydantic import ValidationError

    from hilrt.config import load_config
    from hilrt_dynamixel.backend import DynamixelOptions

    cfg = load_config(args.config)
    if cfg.backend.name != "dynamixel":
        raise CLIError(f"--config {args.config}: backend is {cfg.backend.name!r}, not dynamixel")
    try:
        opts = DynamixelOptions.model_validate(cfg.backend.options)
    except ValidationError as exc:
        e = exc.errors()[0]
        raise CLIError(
            f"--config {args.config}: backend.{'.'.join(map(str, e['loc']))}: {e['msg']}"
        ) from None
    return opts, getattr(opts, args.side)


async def _scan(args: argparse.Namespace) -> list[dict[str, object]]:
    opts, side = _side_options(args)
    if args.port is None:
        if side is None or side.port is None:
            raise CLIError("give --port DEV, or --config CONFIG whose backend names a port for --side")
        args.port = side.port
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
        if side is not None:
            await _calibration_columns(bus, found, opts, side, args)
    finally:
        await bus.close()
    return found


async def _calibration_columns(bus, found, opts, side, args) -> None:  # type: ignore[no-untyped-def]
    """Per found joint id: present position (servo frame), direction, offset, model-frame angle, home."""
    import numpy as np

    from hilrt.motion import robot_model as rm

    cal = side.calibration()
    home = opts.home_pose(args.side)
    servo = np.zeros(rm.N_JOINTS)
    rows = {}
    for s in found:
        if s["id"] not in opts.ids or s["name"] == "unsupported":
            continue
        k = opts.ids.index(s["id"])
        try:
            pulses = await bus.read(int(s["id"]), ct.PRESENT_POSITION, signed=True)
        except Exception as exc:  # a servo that pings but does not read: shown, not fatal
            s["error"] = str(exc)
            continue
        servo[k] = float(ct.model_info(int(s["model"])).pulse_to_rad(pulses))
        rows[k] = s
    q = cal.from_servo(servo)  # the same conversion the arm applies
    for k, s in rows.items():
        s.update(
            joint=f"{args.side}_{rm.JOINTS[k]}",
            servo_rad=round(float(servo[k]), 5),
            direction=int(cal.directions[k]),
            offset=float(cal.offsets[k]),
            position=round(float(q[k]), 5),
            home=float(home[k]),
        )


def scan(args: argparse.Namespace) -> int:
    _check_baud(args.baud)
    found = asyncio.run(_scan(args))
    if args.json:
        print(json.dumps({"port": args.port, "servos": found}))
    else:
        for s in found:
            line = f"id {s['id']:3d}  model {s['model']:5d}  firmware {s['firmware']:3d}  {s['name']}"
            if "joint" in s:
                line += (
                    f"  {s['joint']}: servo {s['servo_rad']:+.4f} rad, direction {s['direction']:+d}, "
                    f"offset {s['offset']:+.4f} -> {s['position']:+.4f} rad (home {s['home']:+.4f})"
                )
            print(line)
        print(f"{len(found)} servo(s) on {args.port}")
    return 0 if found else 1


async def _reboot(args: argparse.Namespace) -> list[dict[str, object]]:
    bus = DynamixelBus(args.port, args.baud, timeout=args.timeout, retries=1)
    try:
        await bus.open()
    except BusError as exc:
        raise CLIError(str(exc)) from None
    out: list[dict[str, object]] = []
    try:
        for i in args.ids_list:
            row: dict[str, object] = {"id": i}
            try:
                row["before"] = await bus.read(i, ct.HARDWARE_ERROR_STATUS, timeout=args.timeout)
                await bus.request(pr.reboot(i), [i], "reboot", args.timeout, 0)
            except BusError as exc:
                row["error"] = str(exc)
            out.append(row)
        await asyncio.sleep(args.wait)
        for row in out:
            if "error" in row:
                continue
            try:
                row["after"] = await bus.read(int(row["id"]), ct.HARDWARE_ERROR_STATUS, timeout=args.timeout)  # type: ignore[call-overload]
            except BusError as exc:
                row["error"] = f"no answer after the reboot: {exc}"
    finally:
        await bus.close()
    return out


def reboot(args: argparse.Namespace) -> int:
    _check_baud(args.baud)
    rows = asyncio.run(_reboot(args))
    if args.json:
        print(json.dumps({"port": args.port, "servos": rows}))
    for r in rows if not args.json else ():
        if "error" in r:
            print(f"servo {r['id']:3d}: {r['error']}")
            continue
        was = pr.describe_hardware_error(int(r["before"])) or "none"  # type: ignore[call-overload]
        now = pr.describe_hardware_error(int(r["after"])) or "none"  # type: ignore[call-overload]
        print(f"servo {r['id']:3d}: rebooted; hardware error before: {was}; after: {now} (torque is off)")
    ok = all("error" not in r and r.get("after") == 0 for r in rows)
    return 0 if ok else 1


def main(args: argparse.Namespace) -> int:
    if args.dxl_command == "emulate":
        return emulate(args)
    if args.dxl_command == "reboot":
        return reboot(args)
    return scan(args)
