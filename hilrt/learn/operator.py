"""The operator of a real robot: prompts in the terminal and on the bus, answered from either.

``Operator.ask(text, choices)`` says what the robot waits for ("put the ball on the stand, press Enter; s skips
this rollout; space e-stops") and blocks until one of the choices is answered:

- in the terminal: one key (the terminal is put in cbreak mode while the operator runs; Enter is ``enter``,
  space is ``space``); when stdin is not a terminal, one line (empty = ``enter``, ``s`` = ``s``, a space =
  ``space``);
- on the bus: the prompt is published on ``hilrt/<robot>/operator/prompt`` (kind ``prompt``, state ``open``,
  re-published every second so a monitor that joins late sees it), and an ``answer`` command
  (``hilrt/<robot>/cmd/answer`` with ``prompt_id`` and ``answer``; only from authenticated sessions, like every
  command: docs/bus.md) answers it; ``hilrt monitor --certs DIR --answer KEY`` sends one;
- with ``yes=True`` (``hilrt run --yes``: the twin and the tests) every prompt is answered ``enter`` at once.
  ``yes`` only answers prompts: when stdin is a terminal its keys are still read, so the keys registered with
  :meth:`on_key` (the e-stop on space and ``e``) work with ``--yes`` too (a pipe is not read with ``yes``).

The first answer wins; the prompt is re-published with state ``answered``, the answer and who gave it.

One keyboard reader: the operator owns the terminal while it runs. Other parts register single keys with
:meth:`on_key` (e.g. the e-stop on space), which are dispatched whether or not a prompt is open.
"""

from __future__ import annotations

import contextlib
import itertools
import logging
import os
import queue
import sys
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import IO, Any

log = logging.getLogger("hilrt.operator")

DEFAULT_CHOICES: dict[str, str] = {"enter": "continue", "s": "skip this rollout", "space": "e-stop"}
REPUBLISH = 1.0
"""s between re-publications of an open prompt."""
_KEYS = {"\n": "enter", "\r": "enter", " ": "space"}


@dataclass(frozen=True)
class Answer:
    """One answered prompt: ``key`` (a choice key) and who answered (``terminal``, ``yes``, or a bus sender)."""

    prompt_id: str
    key: str
    by: str


def _isatty(stream: IO[str]) -> bool:
    """``stream`` is a terminal (False for pseudo-files without a descriptor, e.g. pytest's captured stdin)."""
    try:
        return os.isatty(stream.fileno())
    except (AttributeError, OSError, ValueError):
        return False


class OperatorTimeout(TimeoutError):
    """No answer within the prompt's timeout."""


class Operator:
    """Terminal + bus prompts (see the module docstring).

    Args:
        robot: the robot's bus name (``robot.name``).
        yes: answer every prompt ``enter`` at once.
        bus: a :class:`hilrt.bus.session.BusSession` (or None: terminal only).
        stdin, stdout: the terminal (default ``sys.stdin``/``sys.stderr``); ``stdin=None`` with
            ``terminal=False`` reads nothing (bus only).
    """

    def __init__(
        self,
        robot: str = "basketbot",
        *,
        yes: bool = False,
        bus: Any = None,
        stdin: IO[str] | None = None,
        stdout: IO[str] | None = None,
        terminal: bool = True,
    ) -> None:
        self.robot = robot
        self.yes = yes
        self.bus = bus
        self.out = stdout if stdout is not None else sys.stderr
        src = (stdin if stdin is not None else sys.stdin) if terminal else None
        # --yes answers the prompts, it does not take the keyboard away: a terminal keeps its e-stop keys.
        self._in = src if src is not None and (not yes or _isatty(src)) else None
        self._answers: queue.Queue[tuple[str, str, str]] = queue.Queue()  # (prompt_id, key, by)
        self._key_callbacks: dict[str, list[Callable[[], Any]]] = {}
        self._current: str | None = None
        self._ids = itertools.count(1)
        self._tag = f"{os.getpid()}-{int(time.time())}"
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._eof = self._in is None and not yes
        """No terminal input (stdin closed, or none): only the bus can answer."""
        self._old_tty: Any = None
        self._reader: threading.Thread | None = None
        self._listener: Any = None
        self.history: list[Answer] = []
        if bus is not None:
            from hilrt.bus.commands import CommandListener

            self._listener = CommandListener(bus, robot, self._on_command)
        if self._in is not None:
            self._start_reader()

    # -- keys ----------------------------------------------------------------------------------------------
    def on_key(self, key: str, callback: Callable[[], Any]) -> None:
        """Call ``callback()`` (on the reader thread) whenever ``key`` (``space``, a letter) is pressed."""
        self._key_callbacks.setdefault(key, []).append(callback)

    def _start_reader(self) -> None:
        assert self._in is not None
        tty_fd = self._in.fileno() if _isatty(self._in) else None
        if tty_fd is not None:
            import termios
            import tty

            self._old_tty = (tty_fd, termios.tcgetattr(tty_fd))
            tty.setcbreak(tty_fd)
        self._reader = threading.Thread(
            target=self._read_keys if tty_fd is not None else self._read_lines,
            name="hilrt-operator",
            daemon=True,
        )
        self._reader.start()

    def _read_keys(self) -> None:
        fd = self._in.fileno()  # type: ignore[union-attr]
        while not self._stop.is_set():
            try:
                ch = os.read(fd, 1).decode(errors="replace")
            except OSError:
                break
            if not ch:
                break
            self._key(_KEYS.get(ch, ch.lower()))
        self._eof = True
        self._answers.put(("", "", "eof"))

    def _read_lines(self) -> None:
        assert self._in is not None
        try:
            for line in self._in:
                if self._stop.is_set():
                    return
                text = line.rstrip("\r\n")
                self._key(
                    "enter" if text == "" else "space" if text.strip() == "" else text.strip().lower()[:1]
                )
        except (OSError, ValueError):
            pass
        self._eof = True
        self._answers.put(("", "", "eof"))  # wakes a waiting ask()

    def _key(self, key: str) -> None:
        for cb in self._key_callbacks.get(key, ()):
            try:
                cb()
            except Exception:
                log.exception("operator: key %r callback failed", key)
        with self._lock:
            current = self._current
        if current is not None:
            self._answers.put((current, key, "terminal"))

    # -- bus -----------------------------------------------------------------------------------------------
    def _on_command(self, cmd: Any) -> None:
        if cmd.verb != "answer":
            return
        self._answers.put((str(cmd.prompt_id), str(cmd.answer), cmd.sender or "bus"))

    def _publish(self, pid: str, text: str, choices: Mapping[str, str], **state: Any) -> None:
        if self.bus is None:
            return
        from hilrt.bus import codec, keys

        try:
            self.bus.put(
                keys.operator_prompt(self.robot), codec.prompt(self.robot, pid, text, dict(choices), **state)
            )
        except Exception as exc:  # the bus is never required to answer in the terminal
            log.warning("operator: could not publish the prompt (%s)", exc)

    # -- asking --------------------------------------------------------------------------------------------
    def ask(
        self, text: str, choices: Mapping[str, str] | None = None, timeout: float | None = None
    ) -> Answer:
        """Say ``text`` with the ``choices`` (key → what it does) and block until one is answered."""
        choices = dict(DEFAULT_CHOICES if choices is None else choices)
        pid = f"{self._tag}-{next(self._ids)}"
        keys_text = "; ".join(f"{'Enter' if k == 'enter' else k}: {v}" for k, v in choices.items())
        if not self.yes:
            while not self._answers.empty():  # keys pressed before the question are not answers to it
                self._answers.get_nowait()
            with self._lock:
                self._current = pid  # before the question is shown: an answer typed right after it counts
        print(f"operator: {text} [{keys_text}]", file=self.out, flush=True)
        if self.yes:
            ans = Answer(pid, "enter", "yes")
            print("operator: (--yes) enter", file=self.out, flush=True)
            self._publish(pid, text, choices, state="answered", answer="enter", by="yes")
            self.history.append(ans)
            return ans
        deadline = None if timeout is None else time.monotonic() + timeout
        try:
            while True:
                if self._eof and self.bus is None:
                    self._publish(pid, text, choices, state="timeout")
                    raise OperatorTimeout(
                        f"nobody can answer {text!r}: the terminal input is closed and there is no bus "
                        "(give --yes to answer every prompt, or run with a terminal)"
                    )
                self._publish(pid, text, choices, state="open")
                wait = (
                    REPUBLISH if deadline is None else max(0.0, min(REPUBLISH, deadline - time.monotonic()))
                )
                try:
                    got_pid, key, by = self._answers.get(timeout=wait)
                except queue.Empty:
                    if deadline is not None and time.monotonic() >= deadline:
                        self._publish(pid, text, choices, state="timeout")
                        raise OperatorTimeout(f"no answer to {text!r} within {timeout:g} s") from None
                    continue
                if by == "eof":
                    continue  # the loop's first check raises when nobody else can answer
                if got_pid != pid:
                    continue
                if key not in choices:
                    print(f"operator: {key!r} is not one of {', '.join(choices)}", file=self.out, flush=True)
                    continue
                ans = Answer(pid, key, by)
                print(f"operator: {key} ({choices[key]}) from {by}", file=self.out, flush=True)
                self._publish(pid, text, choices, state="answered", answer=key, by=by)
                self.history.append(ans)
                return ans
        finally:
            with self._lock:
                self._current = None

    def close(self) -> None:
        self._stop.set()
        if self._old_tty is not None:
            import termios

            fd, old = self._old_tty
            with contextlib.suppress(Exception):
                termios.tcsetattr(fd, termios.TCSADRAIN, old)
            self._old_tty = None
        if self._listener is not None:
            with contextlib.suppress(Exception):
                self._listener.close()
            self._listener = None


__all__ = ["DEFAULT_CHOICES", "Answer", "Operator", "OperatorTimeout"]
