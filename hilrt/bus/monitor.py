"""What ``hilrt monitor`` knows: everything seen on the bus, folded into one snapshot (no terminal code here).

:class:`MonitorState` is fed from Zenoh callbacks (``feed``, ``feed_alive``, ``feed_reply``) and read by the
renderer (``snapshot``), under one lock. The snapshot is plain JSON data; its layout is documented in
docs/bus.md (``hilrt monitor --once --json``).
"""

from __future__ import annotations

import collections
import math
import threading
import time
from typing import Any

from hilrt.bus import codec, keys
from hilrt.bus.session import BusSession

ACTIVE_STATES = frozenset({"starting", "running", "pausing", "paused", "stopping"})
SPARK = "▁▂▃▄▅▆▇█"


def sparkline(values: list[float | None], width: int = 40) -> str:
    """Unicode sparkline of the last ``width`` values (None/NaN as a space); high bar = high value."""
    vals = values[-width:]
    finite = [v for v in vals if v is not None and math.isfinite(v)]
    if not finite:
        return ""
    lo, hi = min(finite), max(finite)
    span = hi - lo
    out = []
    for v in vals:
        if v is None or not math.isfinite(v):
            out.append(" ")
        else:
            out.append(SPARK[0 if span == 0 else min(len(SPARK) - 1, int((v - lo) / span * len(SPARK)))])
    return "".join(out)


def _num(x: Any) -> float | None:
    return float(x) if isinstance(x, int | float) and math.isfinite(x) else None


def arm_loop_summary(arm: dict[str, Any], rate_hz: float | None = None) -> dict[str, Any]:
    """Rate, jitter, lateness and overruns of one arm from a runtime stats entry (hilrt.runtime.stats)."""
    period = arm.get("period") if isinstance(arm.get("period"), dict) else {}
    jitter = arm.get("jitter") if isinstance(arm.get("jitter"), dict) else {}
    lateness = arm.get("lateness") if isinstance(arm.get("lateness"), dict) else {}
    p50 = _num(period.get("p50")) or _num(arm.get("period_p50"))
    rate = _num(arm.get("rate_hz")) or (1.0 / p50 if p50 else None)
    return {
        "rate_hz": rate,
        "nominal_hz": rate_hz,
        "period_p99": _num(period.get("p99")) or _num(arm.get("period_p99")),
        "period_max": _num(period.get("max")) or _num(arm.get("period_max")),
        "jitter": _num(jitter.get("std")) if jitter else _num(arm.get("jitter")),
        "lateness_p99": _num(lateness.get("p99")),
        "overruns": arm.get("overruns"),
        "ticks": arm.get("ticks"),
    }


class MonitorState:
    """Everything the monitor has seen, thread-safe."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self.alive: dict[str, dict[str, Any]] = {}
        self.robots: dict[str, dict[str, Any]] = {}
        self.runs: dict[str, dict[str, Any]] = {}
        self.counts: collections.Counter[str] = collections.Counter()
        self.started = time.time()
        self.last_sample: float | None = None

    # -- feeding (Zenoh threads) ---------------------------------------------------------------------------
    def _robot(self, name: str) -> dict[str, Any]:
        return self.robots.setdefault(
            name, {"arms": {}, "stats": None, "ball": None, "faults": [], "prompt": None}
        )

    def _run(self, run_id: str) -> dict[str, Any]:
        return self.runs.setdefault(
            run_id,
            {
                "status": None,
                "generations": {},
                "last_rollout": None,
                "rollouts_seen": 0,
                "best": None,
                "config": None,
            },
        )

    def feed(self, key: str, msg: dict[str, Any]) -> None:
        now = time.time()
        kind = msg.get("kind")
        with self._lock:
            self.counts[key] += 1
            self.last_sample = now
            if kind == "joint_state":
                arm = self._robot(msg["robot"])["arms"].setdefault(
                    msg["side"], {"times": collections.deque(maxlen=64)}
                )
                arm.update(
                    position=msg["position"],
                    velocity=msg["velocity"],
                    t=msg["t"],
                    seq=msg["seq"],
                    wall=msg["wall"],
                )
                arm["times"].append(now)
                arm["latency"] = now - float(msg["wall"])
            elif kind == "loop_stats":
                self._robot(msg["robot"])["stats"] = msg
            elif kind == "ball":
                self._robot(msg["robot"])["ball"] = msg
            elif kind == "fault":
                faults = self._robot(msg["robot"])["faults"]
                faults.append(msg)
                del faults[:-20]
            elif kind == "prompt":
                self._robot(msg["robot"])["prompt"] = msg
            elif kind == "status":
                self._run(msg["run_id"])["status"] = msg
                self._robot(msg["robot"])
            elif kind == "generation":
                self._run(msg["run_id"])["generations"][int(msg["generation"])] = msg
            elif kind == "rollout":
                r = self._run(msg["run_id"])
                r["last_rollout"] = msg
                r["rollouts_seen"] += 1
            elif kind == "best":
                self._run(msg["run_id"])["best"] = msg
            elif kind == "config":
                self._run(msg["run_id"])["config"] = msg

    def feed_alive(self, key: str, present: bool) -> None:
        info = keys.parse(key)
        with self._lock:
            if present and info.get("topic") == "alive":
                self.alive[key] = {
                    "robot": info["robot"],
                    "component": info["component"],
                    "instance": info["instance"],
                    "since": time.time(),
                }
                if info["component"] == "runner":
                    self._run(info["instance"])
            else:
                self.alive.pop(key, None)

    # -- reading (renderer thread) -------------------------------------------------------------------------
    def active_runs(self) -> list[str]:
        """Runs with a live runner token or an active status, most recently updated first."""
        with self._lock:
            live = {a["instance"] for a in self.alive.values() if a["component"] == "runner"}
            out = []
            for rid, r in self.runs.items():
                st = r["status"]
                if rid in live or (st is not None and st["state"] in ACTIVE_STATES and not live):
                    out.append((st["wall"] if st else 0.0, rid))
        return [rid for _, rid in sorted(out, reverse=True)]

    def snapshot(self, run_id: str | None = None, robot: str | None = None) -> dict[str, Any]:
        """JSON-able summary; ``run_id``/``robot`` narrow it (default: every run and robot seen)."""
        active = self.active_runs()
        now = time.time()
        with self._lock:
            runs = {}
            for rid, r in self.runs.items():
                if run_id is not None and rid != run_id:
                    continue
                runs[rid] = self._run_summary(rid, r, rid in active)
            robots = {}
            for name, rb in self.robots.items():
                if robot is not None and name != robot:
                    continue
                robots[name] = self._robot_summary(rb, now)
            alive = sorted(
                (
                    {k: v for k, v in a.items() if k != "since"}
                    for a in self.alive.values()
                    if robot is None or a["robot"] == robot
                ),
                key=lambda a: (a["robot"], a["component"], a["instance"]),
            )
            return {
                "v": codec.SCHEMA_VERSION,
                "time": now,
                "active_runs": [r for r in active if run_id is None or r == run_id],
                "alive": alive,
                "runs": runs,
                "robots": robots,
                "samples": dict(self.counts),
            }

    @staticmethod
    def _run_summary(rid: str, r: dict[str, Any], active: bool) -> dict[str, Any]:
        st = r["status"] or {}
        gens = [r["generations"][g] for g in sorted(r["generations"])]
        history = list(st.get("history") or [])
        if len(gens) > len(history):
            history = [g.get("generation_best_cost") for g in gens]
        best = r["best"]
        cfg = (r["config"] or {}).get("config") or {}
        last = r["last_rollout"]
        return {
            "run_id": rid,
            "active": active,
            "state": st.get("state"),
            "robot": st.get("robot"),
            "name": cfg.get("name"),
            "generation": st.get("generation", gens[-1]["generation"] + 1 if gens else 0),
            "generations": st.get("generations"),
            "rollouts": st.get("rollouts", r["rollouts_seen"]),
            "best_cost": st.get("best_cost", gens[-1]["best_cost"] if gens else None),
            "successes": st.get("successes", gens[-1]["total_successes"] if gens else 0),
            "history": history,
            "sparkline": sparkline(history),
            "message": st.get("message") or st.get("reason") or "",
            "last_command": st.get("last_command"),
            "last_rollout": None
            if last is None
            else {k: last.get(k) for k in ("rollout_id", "generation", "cost", "success", "valid")},
            "best_x": best["x"] if best else None,
        }

    @staticmethod
    def _robot_summary(rb: dict[str, Any], now: float) -> dict[str, Any]:
        stats = rb["stats"] or {}
        extra = stats.get("extra") or {}
        loops = {
            s: arm_loop_summary(a, _num(extra.get("rate_hz"))) for s, a in (stats.get("arms") or {}).items()
        }
        arms = {}
        for side, a in rb["arms"].items():
            times = list(a["times"])
            rate = (
                (len(times) - 1) / (times[-1] - times[0]) if len(times) > 1 and times[-1] > times[0] else None
            )
            arms[side] = {
                "position": a["position"],
                "t": a["t"],
                "seq": a["seq"],
                "age": now - times[-1] if times else None,
                "bus_rate_hz": rate,
                "latency": a.get("latency"),
            }
        ball = rb["ball"]
        return {
            "arms": arms,
            "loop": loops,
            "loop_clock": extra.get("clock"),
            "ball": None
            if ball is None
            else {"xyz": ball["xyz"], "t": ball["t"], "source": ball["source"], "age": now - ball["wall"]},
            "faults": [
                {"fault": f["fault"], "message": f["message"], "side": f.get("side")}
                for f in rb["faults"][-5:]
            ],
            "prompt": None
            if rb.get("prompt") is None
            else {k: rb["prompt"].get(k) for k in ("prompt_id", "text", "choices", "state", "answer", "by")},
        }

    def open_prompt(self, robot: str | None = None, prompt_id: str | None = None) -> dict[str, Any] | None:
        """The latest prompt still open (of ``robot``, with ``prompt_id`` when given), or None."""
        with self._lock:
            for name, rb in self.robots.items():
                p = rb.get("prompt")
                if p is None or p.get("state") != "open" or (robot is not None and name != robot):
                    continue
                if prompt_id is None or p.get("prompt_id") == prompt_id:
                    return dict(p)
        return None


class BusWatcher:
    """Subscribes a session to the whole bus and keeps a :class:`MonitorState` current.

    ``refresh()`` queries every run's status, best and config (a monitor that joins late still sees the
    history and the best parameters); call it every few seconds from a thread.
    """

    def __init__(self, bus: BusSession, state: MonitorState | None = None) -> None:
        self.bus = bus
        self.state = state or MonitorState()
        bus.subscribe(f"{keys.ROOT}/**", self.state.feed)

        def _alive(sample: Any) -> None:
            self.state.feed_alive(str(sample.key_expr), str(sample.kind).endswith("PUT"))

        bus._keep(bus.zenoh.liveliness().declare_subscriber(keys.alive_pattern(), _alive, history=True))

    def refresh(self, timeout: float = 1.0) -> None:
        for topic in ("status", "best", "config"):
            for key, msg in self.bus.get(keys.run_pattern(topic), timeout=timeout):
                self.state.feed(key, msg)
