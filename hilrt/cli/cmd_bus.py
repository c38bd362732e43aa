"""``hilrt bus``: record and replay the Zenoh bus, and create the certificates for authenticated commands.

- ``hilrt bus record --out FILE [--format mcap|jsonl] [--connect EP] [--duration S]``: every sample (key, time,
  payload) as MCAP (default; Foxglove opens it) or JSON lines.
- ``hilrt bus replay FILE [--speed X] [--listen EP | --connect EP]``: republish with the original timing.
- ``hilrt bus export FILE --out DIR``: the recorded run as a run directory, for ``hilrt report``.
- ``hilrt bus certs --out DIR [--host NAME]``: a CA, the hub's and the operator's certificates (cryptography).
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
import time
from pathlib import Path

from hilrt.cli import CLIError


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "bus",
        help="record and replay the Zenoh bus; certificates for commands",
        description="Record the bus to MCAP or JSON lines, replay or export a recording (either format), create "
        "TLS certificates (docs/bus.md).",
    )
    bs = p.add_subparsers(dest="bus_command", metavar="SUBCOMMAND")

    r = bs.add_parser("record", help="record every sample on the bus to MCAP (default) or JSON lines")
    r.add_argument("--out", type=Path, required=True, metavar="FILE", help="recording to write")
    r.add_argument(
        "--format",
        choices=("mcap", "jsonl"),
        help="file format (default: jsonl for a .jsonl FILE, else mcap: one channel per key with its JSON schema)",
    )
    r.add_argument(
        "--connect", action="append", default=[], metavar="ENDPOINT", help="hub (default tcp/127.0.0.1:7447)"
    )
    r.add_argument("--duration", type=float, metavar="S", help="stop after S seconds (default: Ctrl-C)")
    r.add_argument("--key", default="hilrt/**", help="key expression to record (default hilrt/**)")
    r.add_argument("--namespace", help="Zenoh namespace of the rig (bus.namespace)")
    r.add_argument("--force", action="store_true", help="overwrite FILE")
    r.add_argument(
        "--timeout", type=float, default=10.0, metavar="S", help="wait this long for a hub (default 10)"
    )

    y = bs.add_parser("replay", help="republish a recording with its original timing")
    y.add_argument("file", type=Path, metavar="FILE")
    y.add_argument(
        "--speed", type=float, default=1.0, help="pace relative to the recording (2 = twice as fast)"
    )
    y.add_argument("--listen", action="append", default=None, metavar="ENDPOINT",
                   help="listen here as the hub (default tcp/127.0.0.1:7447)")  # fmt: skip
    y.add_argument("--connect", action="append", default=[], metavar="ENDPOINT",
                   help="join an existing hub instead of listening")  # fmt: skip
    y.add_argument("--namespace", help="Zenoh namespace (bus.namespace)")
    y.add_argument("--wait", type=float, default=0.0, metavar="S",
                   help="wait S seconds before replaying (time to start a monitor)")  # fmt: skip
    y.add_argument("--linger", type=float, default=0.0, metavar="S",
                   help="keep answering queries S seconds after the last sample")  # fmt: skip

    x = bs.add_parser("export", help="turn a recording of a run back into a run directory (for hilrt report)")
    x.add_argument("file", type=Path, metavar="FILE")
    x.add_argument("--out", type=Path, required=True, metavar="DIR", help="run directory to create")
    x.add_argument(
        "--run", dest="run_id", metavar="RUN_ID", help="which run (when the recording holds several)"
    )

    c = bs.add_parser("certs", help="create a CA and TLS certificates for the hub and an operator")
    c.add_argument("--out", type=Path, required=True, metavar="DIR")
    c.add_argument("--host", action="append", default=[], metavar="NAME_OR_IP",
                   help="extra name/address the hub is reached at (repeatable; localhost and 127.0.0.1 always)")  # fmt: skip
    c.add_argument("--days", type=int, default=825)
    c.add_argument("--force", action="store_true", help="replace existing certificates")
    p.set_defaults(func=main, _bus_parser=p)


def main(args: argparse.Namespace) -> int:
    cmd = getattr(args, "bus_command", None)
    if cmd is None:
        args._bus_parser.print_help()
        return 2
    return {"record": _record, "replay": _replay, "export": _export, "certs": _certs}[cmd](args)


def _open_client(connect: list[str], namespace: str | None, timeout: float, role: str):  # type: ignore[no-untyped-def]
    from hilrt.bus import BusError, BusSession
    from hilrt.config.schema import BusConfig

    eps = connect or ["tcp/127.0.0.1:7447"]
    for e in eps:
        if "/" not in e:
            raise CLIError(f"--connect {e!r}: an endpoint looks like tcp/HOST:PORT")
    cfg = BusConfig(connect=eps, namespace=namespace, connect_timeout=1.0)
    deadline = time.monotonic() + timeout
    while True:
        try:
            return BusSession.open(cfg, role=role)
        except BusError as exc:
            if time.monotonic() >= deadline:
                raise CLIError(f"no hub at {', '.join(eps)} ({exc})", 1) from None
            time.sleep(0.5)


class _Stopper:
    """A stop event set by SIGTERM (handler restored on exit) or after ``duration`` seconds."""

    def __init__(self, duration: float | None) -> None:
        self.event = threading.Event()
        self._old = None
        if threading.current_thread() is threading.main_thread():
            self._old = signal.signal(signal.SIGTERM, lambda *_: self.event.set())
        self._timer = None
        if duration is not None:
            self._timer = threading.Timer(duration, self.event.set)
            self._timer.daemon = True
            self._timer.start()

    def __enter__(self) -> threading.Event:
        return self.event

    def __exit__(self, *exc: object) -> None:
        self.event.set()
        if self._timer is not None:
            self._timer.cancel()
        if self._old is not None:
            signal.signal(signal.SIGTERM, self._old)


def _record(args: argparse.Namespace) -> int:
    from hilrt.bus.record import Recorder

    if args.out.exists() and not args.force:
        raise CLIError(f"--out {args.out} exists (use --force to overwrite)")
    if args.duration is not None and args.duration <= 0:
        raise CLIError("--duration must be positive")
    bus = _open_client(args.connect, args.namespace, args.timeout, "recorder")
    try:
        try:
            rec = Recorder(bus, args.out, key=args.key, fmt=args.format)
        except (ValueError, OSError) as exc:
            raise CLIError(f"cannot record {args.key!r} to {args.out}: {exc}") from None
        print(
            f"recording {args.key} from {', '.join(bus.endpoints)} to {args.out} ({rec.format}; Ctrl-C to stop)",
            file=sys.stderr,
        )
        try:
            with _Stopper(args.duration) as stop:
                while not stop.wait(0.5):
                    rec.flush()
        except KeyboardInterrupt:
            pass
        finally:
            rec.close()
        print(
            f"{rec.samples} samples, {rec.replies} replies, {rec.liveliness} liveliness changes → {args.out}"
        )
        return 0
    finally:
        bus.close()


def _replay(args: argparse.Namespace) -> int:
    from hilrt.bus import BusError, BusSession
    from hilrt.bus.record import RecordError, Replayer
    from hilrt.config.schema import BusConfig

    if not args.speed > 0:
        raise CLIError(f"--speed must be positive; found {args.speed}")
    try:
        cfg = BusConfig(
            listen=args.listen or ["tcp/127.0.0.1:7447"], connect=args.connect, namespace=args.namespace
        )
    except ValueError as exc:
        raise CLIError(f"bad endpoint: {exc}") from None
    try:
        from hilrt.bus.record import read_recording

        next(iter(read_recording(args.file)), None)  # fail on a bad file before opening the bus
    except RecordError as exc:
        raise CLIError(str(exc)) from None
    try:
        if args.connect:
            bus = BusSession.open(cfg, role="replay", hub=False, connect=args.connect)
        else:
            bus = BusSession.open(cfg, role="replay", fallback_to_client=False)
    except BusError as exc:
        raise CLIError(str(exc), 1) from None
    try:
        try:
            rp = Replayer(bus, args.file)
        except RecordError as exc:
            raise CLIError(str(exc)) from None
        print(
            f"replaying {len(rp.records)} records ({rp.duration:.1f} s at ×{args.speed:g}) on "
            f"{', '.join(bus.endpoints)}",
            file=sys.stderr,
        )
        try:
            with _Stopper(None) as stop:
                if args.wait > 0:
                    stop.wait(args.wait)
                n = rp.run(speed=args.speed, stop=stop)
                if args.linger > 0:
                    stop.wait(args.linger)
        except KeyboardInterrupt:
            n = rp.published
        rp.close()
        extra = f", {rp.skipped_commands} commands not replayed" if rp.skipped_commands else ""
        print(f"replayed {n} samples{extra}")
        return 0
    finally:
        bus.close()


def _export(args: argparse.Namespace) -> int:
    import yaml

    from hilrt.bus.record import RecordError, extract_run
    from hilrt.learn.rundir import RunDir

    try:
        run = extract_run(args.file, args.run_id)
    except RecordError as exc:
        raise CLIError(str(exc)) from None
    if run["config"] is None:
        raise CLIError(
            f"{args.file}: the run's config was never recorded (the recorder asks for it when a run appears; "
            "start `hilrt bus record` before or during the run)"
        )
    if (args.out / "config.yaml").exists() or (args.out / "rollouts.jsonl").exists():
        raise CLIError(f"--out {args.out} already holds a run")
    args.out.mkdir(parents=True, exist_ok=True)
    rd = RunDir(args.out)
    try:
        rd.write_config(yaml.safe_dump(run["config"], sort_keys=False))
        for rec in run["rollouts"]:
            rd.append_rollout(rec)
        for rec in run["generations"]:
            rd.append_generation(rec)
        if run["best"] is not None:
            rd.write_best(run["best"])
        st = dict(run["status"] or {})
        state = st.pop("state", "unknown")
        rd.write_status(state, exported_from=str(args.file), **{k: v for k, v in st.items() if k != "v"})
    finally:
        rd.close()
    print(
        f"{args.out}: run {run['run_id']}, {len(run['rollouts'])} rollouts, {len(run['generations'])} generations"
        f"{'' if run['best'] else ', no best parameters'} (hilrt report {args.out})"
    )
    return 0


def _certs(args: argparse.Namespace) -> int:
    from hilrt.bus.auth import CertError, generate_certs

    try:
        files = generate_certs(args.out, hosts=args.host, days=args.days, force=args.force)
    except CertError as exc:
        raise CLIError(str(exc)) from None
    print("\n".join(str(f) for f in files))
    print(
        f"hub: set bus.certs: {args.out} in the experiment (keep ca.key private);\n"
        f"operator: hilrt monitor --certs {args.out} --connect tls/HOST:7448 --send estop",
        file=sys.stderr,
    )
    return 0
