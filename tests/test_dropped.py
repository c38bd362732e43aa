"""Dropped errors are logged once, then rate-limited, never swallowed (hilrt.dropped)."""

from __future__ import annotations

import logging

import pytest

from hilrt.dropped import DropLog, logged


def test_first_drop_is_logged_then_rate_limited(caplog: pytest.LogCaptureFixture) -> None:
    d = DropLog(logging.getLogger("t.drop"), every=3600.0)
    with caplog.at_level(logging.WARNING, "t.drop"):
        for _ in range(250):  # a publisher failing at the control rate for one second
            d.drop("bus: joint state not published", OSError("congested"))
    msgs = [r.getMessage() for r in caplog.records]
    assert (
        len(msgs) == 1
        and "OSError('congested')" in msgs[0]
        and d.count["bus: joint state not published"] == 250
    )


def test_logged_replaces_suppress(caplog: pytest.LogCaptureFixture) -> None:
    log = logging.getLogger("t.logged")
    with caplog.at_level(logging.WARNING, "t.logged"):
        with logged(log, "closing"):
            raise RuntimeError("port gone")
        with logged(log, "closing"):
            raise RuntimeError("port gone")
    assert [r.getMessage().split(":")[0] for r in caplog.records] == ["closing"]
