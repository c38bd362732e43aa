"""``hilrt monitor``: live dashboard of a run or robot over Zenoh.

Read-only by default: it connects as a client (``--connect``, default the local hub ``tcp/127.0.0.1:7447``),
subscribes to ``hilrt/**`` and the liveliness tokens, and queries each run's status, best parameters and
config. With ``--certs DIR`` it connects over mutual TLS as the operator and ``--send VERB`` gives a command
(pause, resume, stop, estop), which the hub accepts only from such sessions; on a terminal the live dashboard
then also takes single keys (p pause, r resume, s stop, e e-stop, q quit).
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import threading
import time
from pathlib import Path
from typing import Any, ClassVar

from hilrt.cli import CLIError
from hilrt.dropped import DropLog


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "monitor",
        help="live dashboard of a run or robot over Zenoh",
        description="Live dashboard of everything on the bus for a robot or a run: components alive, per-arm "
        "loop rate, jitter, overruns, joint positions, generation, best cost, fitness sparkline, successes, "
        "last ball position. Read-only unless given operator credentials (--certs).",
    )
    p.add_argument(
        "--connect",
        action="append",
        default=[],
        metavar="ENDPOINT",
        help="hub endpoint, e.g. tcp/192.168.1.10:7447 (default tcp/127.0.0.1:7447; with --certs "
        "tls/127.0.0.1:7448); repeatable",
    )
    p.add_argument("--run", dest="run_id", metavar="RUN_ID", help="show only this run")
    p.add_argument("--robot", metavar="NAME", help="show only this robot")
    p.add_argument("--once", action="store_true", help="print one snapshot and exit")
    p.add_argument("--json", action="store_true", help="with --once: the snapshot as JSON (for scripts)")
    p.add_argument(
        "--timeout",
        type=float,
        default=None,
        metavar="S",
        help="give up after S seconds without an active run (exit 1); default: wait forever (--once: 10 s)",
    )
    p.add_argument(
        "--window",
        type=float,
        default=1.5,
        metavar="S",
        help="with --once: collect for S s after a run is seen",
    )
    p.add_argument(
        "--rerun",
        action="store_true",
        help="stream the robot (URDF joints), waypoints, ball trail, hoop and fitness to a rerun viewer",
    )
    p.add_argument(
        "--rerun-connect", metavar="URL", help="with --rerun: a running viewer (rerun+http://HOST:9876/proxy)"
    )
    p.add_argument("--rerun-save", type=Path, metavar="FILE.rrd", help="with --rerun: write an .rrd instead")
    p.add_argument("--duration", type=float, metavar="S", help="with --rerun: stop after S seconds")
    p.add_argument("--namespace", help="Zenoh namespace of the rig (bus.namespace)")
    p.add_argument("--certs", type=Path, metavar="DIR", help="operator credentials (`hilrt bus certs`)")
    p.add_argument(
        "--send",
        choices=("pause", "resume", "stop", "estop"),
        help="send this command to the run/robot and exit (needs --certs)",
    )
    p.add_argument("--reason", default="", help="with --send: why (recorded in the run's status)")
    p.add_argument(
        "--answer",
        metavar="KEY",
        help="answer the robot's open operator prompt with this choice (enter, s, space, …) and exit (needs --certs)",
    )
    p.add_argument("--prompt", metavar="ID", help="with --answer: only this prompt (default: the open one)")
    p.set_defaults(func=main)


def _open(args: argparse.Namespace, deadline: float | None) -> Any:
    from hilrt.bus import BusError, BusSession
    from hilrt.config.schema import BusConfig

    if args.certs is not None:
        args.certs = args.certs.expanduser()
    if args.certs is not None and not args.certs.is_dir():
        raise CLIError(
            f"--certs {args.certs}: no such directory (create one with `hilrt bus certs --out DIR`)"
        )
    identity = "operator" if args.certs is not None else None
    connect = list(args.connect)
    if not connect:
        connect = ["tls/127.0.0.1:7448"] if identity else ["tcp/127.0.0.1:7447"]
    for e in connect:
        if "/" not in e:
            raise CLIError(f"--connect {e!r}: an endpoint looks like tcp/HOST:PORT")
    cfg = BusConfig(connect=connect, namespace=args.namespace, certs=args.certs, connect_timeout=1.0)
    said = False
    while True:
        try:
            return BusSession.open(cfg, role="monitor", certs=args.certs, identity=identity)
        except BusError as exc:
            if deadline is not None and time.monotonic() >= deadline:
                raise CLIError(
                    f"no hub at {', '.join(connect)} ({exc}); is a run or robot started?", 1
                ) from None
            if not said:
                print(f"hilrt monitor: waiting for a hub at {', '.join(connect)} …", file=sys.stderr)
                said = True
            time.sleep(0.5)
        except Exception as exc:  # a certificate zenoh cannot load, a malformed endpoint
            raise CLIError(f"cannot open the bus: {str(exc).split(' at ')[0]}") from None


def _wait_for_run(watcher: Any, args: argparse.Namespace, deadline: float | None) -> bool:
    said = False
    last_refresh = 0.0
    while True:
        if time.monotonic() - last_refresh > 1.0:
            watcher.refresh(timeout=0.5)
            last_refresh = time.monotonic()
        if _has_subject(watcher.state, args):
            return True
        if deadline is not None and time.monotonic() >= deadline:
            return False
        if not said and not args.json:
            print("hilrt monitor: no run active on the bus; waiting …", file=sys.stderr)
            said = True
        time.sleep(0.1)


def _has_subject(state: Any, args: argparse.Namespace) -> bool:
    if args.run_id is not None:
        return args.run_id in state.runs and state.runs[args.run_id]["status"] is not None
    if args.robot is not None:
        return args.robot in state.robots
    return bool(state.active_runs())


def _fmt(x: Any, spec: str = ".4g", unit: str = "") -> str:
    return "–" if x is None else f"{x:{spec}}{unit}"


def render(snap: dict[str, Any], endpoint: str) -> Any:
    """The dashboard as a rich renderable."""
    from rich.console import Group
    from rich.panel import Panel
    from rich.table import Table

    parts: list[Any] = []
    if not snap["active_runs"] and not snap["runs"]:
        parts.append(Panel(f"no run active on {endpoint}; waiting …", title="hilrt monitor"))
    for rid, r in snap["runs"].items():
        t = Table.grid(padding=(0, 2))
        t.add_column(style="bold")
        t.add_column()
        gen = f"{r['generation']}" + (f" / {r['generations']}" if r["generations"] else "")
        t.add_row("state", f"{r['state'] or '?'}" + ("" if r["active"] else " (not live)"))
        t.add_row("generation", gen)
        t.add_row("rollouts", f"{r['rollouts']}   successes {r['successes']}")
        t.add_row("best cost", _fmt(r["best_cost"]))
        t.add_row("fitness", r["sparkline"] or "–")
        if r["last_rollout"]:
            lr = r["last_rollout"]
            t.add_row("last rollout", f"#{lr['rollout_id']} cost {_fmt(lr['cost'])} success {lr['success']}")
        if r["last_command"]:
            t.add_row(
                "last command", f"{r['last_command']['verb']} from {r['last_command'].get('sender') or '?'}"
            )
        if r["message"]:
            t.add_row("message", str(r["message"]))
        parts.append(Panel(t, title=f"run {rid}" + (f" ({r['name']})" if r["name"] else "")))
    for name, rb in snap["robots"].items():
        t = Table(show_edge=False, box=None, padding=(0, 1))
        for col in ("arm", "loop Hz", "jitter µs", "late µs", "overruns", "bus Hz", "q (rad)"):
            if col == "q (rad)":
                t.add_column(col, overflow="fold")
            else:
                t.add_column(col, no_wrap=True, min_width=len(col))
        for side in sorted(set(rb["arms"]) | set(rb["loop"])):
            a, lp = rb["arms"].get(side, {}), rb["loop"].get(side, {})
            q = a.get("position")
            t.add_row(
                side,
                _fmt(lp.get("rate_hz"), ".1f"),
                _fmt(None if lp.get("jitter") is None else lp["jitter"] * 1e6, ".0f"),
                _fmt(None if lp.get("lateness_p99") is None else lp["lateness_p99"] * 1e6, ".0f"),
                _fmt(lp.get("overruns"), "d") if isinstance(lp.get("overruns"), int) else "–",
                _fmt(a.get("bus_rate_hz"), ".0f"),
                " ".join(f"{v:+.2f}" if v is not None else "nan" for v in q) if q else "–",
            )
        rows: list[Any] = [t]
        ball = rb["ball"]
        if ball:
            x, y, z = ball["xyz"]
            rows.append(
                f"ball ({ball['source']}): x {x:+.3f}  y {y:+.3f}  z {z:+.3f} m  (t {ball['t']:.3f} s)"
            )
        for f in rb["faults"]:
            rows.append(f"[red]fault {f['fault']}[/red] {f.get('side') or ''} {f['message']}")
        pr = rb.get("prompt")
        if pr and pr["state"] == "open":
            keys_text = ", ".join(f"{k}: {v}" for k, v in (pr["choices"] or {}).items())
            rows.append(
                f"[yellow]operator prompt {pr['prompt_id']}[/yellow]: {pr['text']} ({keys_text}); "
                "answer with --certs DIR --answer KEY"
            )
        parts.append(
            Panel(
                Group(*rows),
                title=f"robot {name}" + (f" ({rb['loop_clock']} clock)" if rb["loop_clock"] else ""),
            )
        )
    alive = ", ".join(f"{a['component']}@{a['instance']}" for a in snap["alive"]) or "none"
    parts.append(f"alive: {alive}")
    return Group(*parts)


def _local_session(args: argparse.Namespace) -> Any:
    """A session on the hub's local e-stop socket (docs/bus.md, "Threat model"), opened once per monitor."""
    from hilrt.bus import BusError, BusSession
    from hilrt.bus.auth import local_estop_path
    from hilrt.config.schema import BusConfig

    cached = getattr(args, "_local_bus", None)
    if cached is not None:
        return cached
    cfg = BusConfig(connect=list(args.connect) or ["tcp/127.0.0.1:7447"], namespace=args.namespace)
    sock = local_estop_path(cfg, hub=False)
    if sock is None or not sock.exists():
        raise CLIError(
            f"no local e-stop socket at {sock}: the hub does not run on this machine (or its bus.estop_socket "
            "is off); an e-stop from another machine needs operator credentials (--certs DIR)"
        )
    try:
        args._local_bus = BusSession.open(cfg, role="monitor", identity="local")
    except BusError as exc:
        raise CLIError(f"local e-stop socket {sock}: {exc}") from None
    return args._local_bus


def _send_verb(bus: Any, state: Any, args: argparse.Namespace, verb: str) -> tuple[bool, str]:
    """Send one command; (whether a subscriber matched, what to tell the user). CLIError without credentials."""
    from hilrt.bus import send_command

    if args.certs is None:
        if verb != "estop":
            raise CLIError(
                "the monitor is read-only: commands need operator credentials (--certs DIR, made by "
                "`hilrt bus certs`, and a hub started with bus.certs); only the e-stop is accepted without "
                "them, from this machine"
            )
        bus = _local_session(args)
    run_id = args.run_id
    robot = args.robot
    if robot is None or (run_id is None and verb != "estop"):
        active = state.active_runs()
        if run_id is None and active:
            run_id = active[0]
        st = state.runs.get(run_id, {}).get("status") if run_id else None
        robot = robot or (st or {}).get("robot")
    if robot is None:
        raise CLIError("no run found to command; give --robot NAME (and --run RUN_ID)", 1)
    matched = send_command(bus, robot, verb, run_id=run_id, reason=args.reason, sender="hilrt-monitor")
    return matched, f"sent {verb} to hilrt/{robot}/cmd/{verb}" + (
        "" if matched else " (no subscriber matched)"
    )


def _answer(watcher: Any, args: argparse.Namespace, deadline: float | None, endpoint: str) -> int:
    """Wait for an open operator prompt and answer it (``--answer KEY [--prompt ID]``)."""
    from hilrt.bus import send_command

    if args.certs is None:
        raise CLIError("answering the operator's prompts needs operator credentials (--certs DIR)")
    while True:
        p = watcher.state.open_prompt(args.robot, args.prompt)
        if p is not None:
            break
        if deadline is not None and time.monotonic() >= deadline:
            raise CLIError(f"no open operator prompt on {endpoint}", 1)
        time.sleep(0.1)
    if args.answer not in (p.get("choices") or {}):
        raise CLIError(f"--answer {args.answer!r}: the prompt's choices are {', '.join(p['choices'])}")
    matched = send_command(
        watcher.bus,
        p["robot"],
        "answer",
        prompt_id=p["prompt_id"],
        answer=args.answer,
        sender="hilrt-monitor",
        reason=args.reason,
    )
    print(
        f"answered prompt {p['prompt_id']} ({p['text']!r}) with {args.answer}"
        + ("" if matched else " (no subscriber matched)")
    )
    return 0 if matched else 1


def _send(bus: Any, state: Any, args: argparse.Namespace) -> int:
    matched, msg = _send_verb(bus, state, args, args.send)
    print(msg)
    return 0 if matched else 1


class _Keys:
    """Single-key commands on a terminal, only with credentials: p pause, r resume, s stop, e e-stop, q quit."""

    VERBS: ClassVar[dict[str, str]] = {"p": "pause", "r": "resume", "s": "stop", "e": "estop"}

    def __init__(self, bus: Any, watcher: Any, args: argparse.Namespace) -> None:
        import termios
        import tty

        self.bus, self.watcher, self.args = bus, watcher, args
        self.fd = sys.stdin.fileno()
        self._old = termios.tcgetattr(self.fd)
        tty.setcbreak(self.fd)
        self.quit = threading.Event()
        self.last = ""
        threading.Thread(target=self._read, name="hilrt-monitor-keys", daemon=True).start()

    @staticmethod
    def available(args: argparse.Namespace) -> bool:
        return sys.stdin.isatty()  # without --certs only the e-stop key works (the local socket)

    def _read(self) -> None:
        import os
        import select

        while not self.quit.is_set():
            ready, _, _ = select.select([self.fd], [], [], 0.2)
            if not ready:
                continue
            ch = os.read(self.fd, 1).decode(errors="ignore").lower()
            if ch == "q":
                self.quit.set()
            elif ch in self.VERBS:
                verb = self.VERBS[ch]
                self.last = f"sending {verb} …"
                threading.Thread(target=self._send, args=(verb,), daemon=True).start()

    def _send(self, verb: str) -> None:
        try:
            _, self.last = _send_verb(self.bus, self.watcher.state, self.args, verb)
        except CLIError as exc:
            self.last = str(exc)

    def footer(self) -> str:
        return "keys: p pause · r resume · s stop · e E-STOP · q quit" + (
            f"   [{self.last}]" if self.last else ""
        )

    def restore(self) -> None:
        import termios

        self.quit.set()
        termios.tcsetattr(self.fd, termios.TCSADRAIN, self._old)


def main(args: argparse.Namespace) -> int:
    from hilrt.bus.monitor import BusWatcher

    timeout = (
        args.timeout
        if args.timeout is not None
        else (10.0 if args.once or args.send or getattr(args, "answer", None) else None)
    )
    if timeout is not None and timeout <= 0:
        raise CLIError(f"--timeout must be positive; found {timeout}")
    if args.json and not args.once:
        raise CLIError("--json needs --once (the live dashboard is for terminals)")
    deadline = None if timeout is None else time.monotonic() + timeout
    if args.rerun:
        return _rerun(args, deadline)
    if args.rerun_connect or args.rerun_save or args.duration is not None:
        raise CLIError("--rerun-connect, --rerun-save and --duration go with --rerun")
    bus = _open(args, deadline)
    endpoint = ", ".join(bus.endpoints)
    try:
        watcher = BusWatcher(bus)
        if getattr(args, "answer", None):
            return _answer(watcher, args, deadline, endpoint)
        if args.send:
            if not _wait_for_run(watcher, args, deadline) and args.robot is None:
                raise CLIError(f"no run active on {endpoint} after {timeout:g} s; give --robot NAME", 1)
            return _send(bus, watcher.state, args)
        if args.once:
            if not _wait_for_run(watcher, args, deadline):
                what = f"run {args.run_id}" if args.run_id else f"robot {args.robot}" if args.robot else "run"
                raise CLIError(f"no {what} active on {endpoint} after {timeout:g} s", 1)
            time.sleep(max(0.0, args.window))
            watcher.refresh(timeout=0.5)
            snap = watcher.state.snapshot(run_id=args.run_id, robot=args.robot)
            snap["endpoint"] = endpoint
            if args.json:
                print(json.dumps(snap, indent=1, allow_nan=False, default=str))
            else:
                from rich.console import Console

                Console().print(render(snap, endpoint))
            return 0
        return _live(watcher, args, endpoint, deadline, timeout)
    finally:
        bus.close()
        local = getattr(args, "_local_bus", None)
        if local is not None:
            local.close()


def _live(
    watcher: Any, args: argparse.Namespace, endpoint: str, deadline: float | None, timeout: float | None
) -> int:
    from rich.console import Console, Group
    from rich.live import Live

    stop = threading.Event()

    drops = DropLog(logging.getLogger("hilrt.monitor"))

    def refresher() -> None:
        # A failed refresh (a hub that went away, a query timeout) is logged rate-limited and retried: the
        # dashboard keeps its live subscriptions and picks up the hub again when it comes back.
        while not stop.wait(2.0):
            try:
                watcher.refresh(timeout=0.5)
            except Exception as exc:
                drops.drop("monitor: refresh of run status failed", exc)

    watcher.refresh(timeout=0.5)
    th = threading.Thread(target=refresher, name="hilrt-monitor-refresh", daemon=True)
    th.start()
    keys = _Keys(watcher.bus, watcher, args) if _Keys.available(args) else None
    try:
        with Live(console=Console(), refresh_per_second=4, screen=False) as live:
            while keys is None or not keys.quit.is_set():
                snap = watcher.state.snapshot(run_id=args.run_id, robot=args.robot)
                footer = keys.footer() if keys else "read-only (commands need --certs; e-stop: --send estop)"
                live.update(Group(render(snap, endpoint), footer))
                if (
                    deadline is not None
                    and not _has_subject(watcher.state, args)
                    and time.monotonic() > deadline
                ):
                    raise CLIError(f"no run active on {endpoint} after {timeout:g} s", 1)
                time.sleep(0.25)
    except KeyboardInterrupt:  # Ctrl-C is how one leaves a dashboard
        return 0
    finally:
        stop.set()
        if keys is not None:
            keys.restore()
    return 0


def _rerun(args: argparse.Namespace, deadline: float | None) -> int:
    from hilrt.viz.rerun_view import RerunView, watch_bus

    if args.duration is not None and args.duration <= 0:
        raise CLIError(f"--duration must be positive; found {args.duration}")
    if args.once or args.json or args.send:
        raise CLIError("--rerun streams to a viewer; it does not go with --once, --json or --send")
    bus = _open(args, deadline)
    try:
        if args.rerun_save is not None:
            view = RerunView.to_file(args.rerun_save)
        else:
            view = RerunView.viewer(connect=args.rerun_connect)
        with view:
            where = args.rerun_save or args.rerun_connect or "a rerun viewer"
            print(f"streaming {', '.join(bus.endpoints)} to {where} (Ctrl-C to stop)", file=sys.stderr)
            try:
                n = watch_bus(view, bus, duration=args.duration)
            except KeyboardInterrupt:
                n = -1
        if n >= 0:
            print(f"{n} messages → {where}", file=sys.stderr)
        return 0
    finally:
        bus.close()
