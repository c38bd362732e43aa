"""What a user watches during ``hilrt run``: a rich progress display on a terminal, log lines elsewhere."""

from __future__ import annotations

import logging
import sys
import time
from typing import IO, Any

log = logging.getLogger("hilrt.learn")


def _eta(seconds: float | None) -> str:
    if seconds is None or seconds != seconds or seconds == float("inf"):
        return "?"
    s = round(seconds)
    return f"{s // 3600}:{s // 60 % 60:02d}:{s % 60:02d}" if s >= 3600 else f"{s // 60}:{s % 60:02d}"


def _rate(rec: dict[str, Any]) -> str:
    rate = rec.get("rollouts_per_s")
    return "?" if rate is None else f"{rate:.1f}"


def summary_line(rec: dict[str, Any], total: int, eta: float | None) -> str:
    """One line per generation (plain mode, and the rich display's text)."""
    best = rec.get("best_so_far") or {}
    return (
        f"gen {rec['generation'] + 1}/{total}  rollouts {rec['rollouts_total']}  "
        f"best {rec['cost_best']:.4g} (run {best.get('cost', float('nan')):.4g})  mean {rec['cost_mean']:.4g}  "
        f"successes {rec['successes']} (run {rec['successes_total']})  "
        f"{_rate(rec)} rollouts/s  ETA {_eta(eta)}"
    )


class Progress:
    """Generation progress. ``rich`` when ``stream`` is a terminal, plain log lines otherwise.

    Call :meth:`start`, then :meth:`rollout` per finished rollout and :meth:`generation` per generation,
    then :meth:`close`.
    """

    def __init__(self, stream: IO[str] | None = None, rich: bool | None = None, quiet: bool = False) -> None:
        self.stream = stream or sys.stderr
        self.quiet = quiet
        self.rich = (self.stream.isatty() if rich is None else rich) and not quiet
        self._progress: Any = None
        self._gen_task: Any = None
        self._roll_task: Any = None
        self.total = 0
        self._t0 = time.perf_counter()
        self._done0 = 0

    def start(self, name: str, total: int, done: int, popsize: int) -> None:
        self.total, self._done0, self._t0 = total, done, time.perf_counter()
        if self.rich:
            from rich.console import Console
            from rich.progress import BarColumn, MofNCompleteColumn, TextColumn, TimeRemainingColumn
            from rich.progress import Progress as RichProgress

            self._progress = RichProgress(
                TextColumn("[bold]{task.description}"),
                BarColumn(),
                MofNCompleteColumn(),
                TimeRemainingColumn(),
                TextColumn("{task.fields[info]}"),
                console=Console(file=self.stream),
                transient=False,
            )
            self._progress.start()
            self._gen_task = self._progress.add_task(name, total=total, completed=done, info="")
            self._roll_task = self._progress.add_task("rollouts", total=popsize, info="")
        elif not self.quiet:
            log.info("%s: generation %d of %d, %d rollouts per generation", name, done + 1, total, popsize)

    def begin_generation(self, generation: int, popsize: int) -> None:
        if self._progress is not None:
            self._progress.reset(self._roll_task, total=popsize, description=f"gen {generation + 1} rollouts")

    def rollout(self, result: Any) -> None:
        if self._progress is not None:
            self._progress.advance(self._roll_task)

    def eta(self, done: int) -> float | None:
        ran = done - self._done0
        if ran <= 0:
            return None
        return (time.perf_counter() - self._t0) / ran * max(0, self.total - done)

    def generation(self, rec: dict[str, Any]) -> None:
        done = rec["generation"] + 1
        eta = self.eta(done)
        if self._progress is not None:
            best = rec.get("best_so_far") or {}
            info = (
                f"best {best.get('cost', float('nan')):.4g}  mean {rec['cost_mean']:.4g}  "
                f"successes {rec['successes_total']}  {_rate(rec)} rollouts/s"
            )
            self._progress.update(self._gen_task, completed=done, info=info)
        elif not self.quiet:
            log.info("%s", summary_line(rec, self.total, eta))

    def close(self) -> None:
        if self._progress is not None:
            self._progress.stop()
            self._progress = None
