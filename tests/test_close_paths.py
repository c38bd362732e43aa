"""Closing never raises, and never hides what went wrong: the errors a close expects are dropped, any other is
logged (hilrt.dropped) or raised, not swallowed by ``suppress(Exception)``."""

from __future__ import annotations

import logging
import multiprocessing as mp
import os
import signal
from pathlib import Path

import pytest

from hilrt.config import ExperimentConfig, PluginSection
from hilrt.learn.episode import EpisodeSpec
from hilrt.learn.operator import Operator
from tests.learn_helpers import PARTS, fake_manager


def test_a_worker_whose_backend_fails_to_close_says_so(tmp_path: Path, caplog) -> None:
    from hilrt.learn.process_pool import _worker_main

    cfg = ExperimentConfig(name="fake", seed=1)
    cfg.task.reward = "fake"
    cfg.backend = PluginSection(name="faulty", broken_close=True)
    cfg.bus.enabled = False
    spec = EpisodeSpec.for_run(cfg, fake_manager(), PARTS)
    parent, child = mp.Pipe()
    parent.send(None)  # stop at once: the worker builds its episode, then closes it
    old = signal.getsignal(signal.SIGINT)  # a worker ignores Ctrl-C (its parent handles it)
    try:
        with caplog.at_level(logging.WARNING, logger="hilrt.learn"):
            _worker_main(child, spec, "process-7")  # in this process: the same body a worker runs
    finally:
        signal.signal(signal.SIGINT, old)
    assert parent.recv()[0] == "ready"
    (rec,) = [r for r in caplog.records if "closing the episode" in r.getMessage()]
    assert "process-7" in rec.getMessage() and "fake backend failed to close" in rec.getMessage()


def test_an_operator_whose_terminal_went_away_closes_with_a_warning(caplog) -> None:
    master, slave = os.openpty()
    tty = os.fdopen(slave, "r")
    op = Operator("bot", stdin=tty, stdout=open(os.devnull, "w"))  # noqa: SIM115 - closed by the test's end
    assert op._old_tty is not None  # a terminal: cbreak mode, to be restored on close
    os.close(slave)  # the terminal is gone before the operator closes (a hung-up ssh session)
    try:
        with caplog.at_level(logging.WARNING, logger="hilrt.operator"):
            op.close()
        assert any("could not restore the terminal" in r.getMessage() for r in caplog.records)
        assert op._old_tty is None
    finally:
        os.close(master)
        op.out.close()
        with pytest.raises(OSError):
            tty.close()  # its descriptor was closed above


@pytest.mark.zenoh
def test_forgetting_an_entity_twice_is_fine_and_a_real_error_is_not_hidden() -> None:
    from hilrt.bus.session import BusSession
    from hilrt.testing.bus import loopback_bus_config

    with BusSession.open(loopback_bus_config(), role="hub") as bus:
        sub = bus.subscribe("hilrt/x/**", lambda k, m: None)
        sub.undeclare()  # undeclared behind the session's back
        bus.forget(sub)  # Zenoh says "Undeclared subscriber": expected, dropped

        class Broken:
            def undeclare(self) -> None:
                raise RuntimeError("not a Zenoh error")

        with pytest.raises(RuntimeError, match="not a Zenoh error"):
            bus.forget(Broken())


def test_a_twin_that_never_started_closes_without_an_attribute_error(monkeypatch) -> None:
    """The twin's process printed something else than its paths: close() runs before the control channel
    exists, and the error says why the twin did not start (an AttributeError was hidden here before)."""
    import subprocess
    import sys

    from hilrt_dynamixel import twin as twin_mod

    real = subprocess.Popen

    def fake_popen(cmd, **kw):  # the twin's command line, replaced by a process that prints garbage
        return real([sys.executable, "-c", "print('no paths'); import sys; sys.stdin.read()"], **kw)

    monkeypatch.setattr(twin_mod.subprocess, "Popen", fake_popen)
    with pytest.raises(RuntimeError, match=r"did not start .*no paths"):
        twin_mod.TwinProcess(ExperimentConfig(name="x"))
