"""The operator: prompts answered from the terminal (a pipe and a real pty), by --yes, and over the bus by
`hilrt monitor --certs DIR --answer KEY` (mutual TLS); an unauthenticated answer is dropped by the hub."""

from __future__ import annotations

import io
import os
import threading
import time

import pytest

from hilrt.bus import BusSession, send_command
from hilrt.bus.auth import generate_certs
from hilrt.cli import main as cli
from hilrt.learn.operator import Operator, OperatorTimeout
from hilrt.testing import loopback_bus_config
from tests.bus_helpers import wait_until


def test_terminal_pipe_answers_and_ignores_other_keys() -> None:
    r, w = os.pipe()
    out = io.StringIO()
    with os.fdopen(r, "r") as rin:
        op = Operator(stdin=rin, stdout=out)
        os.write(w, b"x\n")  # before the question: not an answer to it
        time.sleep(0.1)
        threading.Timer(0.2, lambda: os.write(w, b"q\ns\n")).start()
        ans = op.ask("put the ball on the stand")
        op.close()
        os.close(w)
    assert (ans.key, ans.by) == ("s", "terminal")
    assert "'q' is not one of enter, s, space" in out.getvalue()


def test_pty_single_keys_and_key_callbacks() -> None:
    master, slave = os.openpty()
    hits: list[str] = []
    with os.fdopen(slave, "r") as tin:
        op = Operator(stdin=tin, stdout=io.StringIO())
        op.on_key("space", lambda: hits.append("estop"))
        threading.Timer(0.2, lambda: os.write(master, b" ")).start()
        first = op.ask("ready?")
        threading.Timer(0.2, lambda: os.write(master, b"\r")).start()  # Enter, no line buffering
        second = op.ask("ready?")
        op.close()
    os.close(master)
    assert (first.key, second.key) == ("space", "enter") and hits == ["estop"]


def test_yes_and_timeout() -> None:
    op = Operator(yes=True, stdout=io.StringIO())
    assert op.ask("put the ball on the stand").by == "yes"
    quiet = Operator(terminal=False, stdout=io.StringIO())
    with pytest.raises(OperatorTimeout):
        quiet.ask("anyone?", timeout=0.2)


@pytest.fixture(scope="module")
def certs(tmp_path_factory):
    d = tmp_path_factory.mktemp("certs")
    generate_certs(d)
    return d


def test_monitor_answers_over_tls_and_an_intruder_cannot(certs) -> None:
    cfg = loopback_bus_config(certs=certs)
    hub = BusSession.open(cfg, role="runner")
    intruder = BusSession.open(cfg, role="monitor")  # plain TCP, no credentials
    op = Operator("bot", bus=hub, terminal=False, stdout=io.StringIO())
    seen: list[dict] = []
    intruder.subscribe("hilrt/bot/operator/prompt", lambda k, m: seen.append(m), kind="prompt")
    result: dict = {}
    th = threading.Thread(target=lambda: result.update(a=op.ask("put the ball on the stand", timeout=20)))
    th.start()
    try:
        assert wait_until(lambda: any(m["state"] == "open" for m in seen), 5.0), "the prompt reaches the bus"
        pid = next(m["prompt_id"] for m in seen if m["state"] == "open")
        send_command(intruder, "bot", "answer", prompt_id=pid, answer="s", wait=1.0)
        time.sleep(0.5)
        assert th.is_alive(), "an unauthenticated answer must not answer the prompt"
        argv = ["monitor", "--connect", cfg.tls_listen[0], "--certs", str(certs), "--robot", "bot",
                "--answer", "enter", "--timeout", "10"]  # fmt: skip
        assert cli(argv) == 0
        th.join(10)
        assert result["a"].key == "enter" and result["a"].by == "hilrt-monitor"
        assert wait_until(lambda: any(m["state"] == "answered" and m["by"] == "hilrt-monitor" for m in seen))
    finally:
        op.close()
        intruder.close()
        hub.close()


def test_backend_asks_before_the_first_motion(configs_dir) -> None:
    import asyncio

    from hilrt.config import load_config
    from hilrt_dynamixel.backend import DynamixelBackend, DynamixelOptions, OperatorStop

    cfg = load_config(configs_dir / "hil_loop.yaml", ["bus.enabled=false"])
    opts = DynamixelOptions.model_validate({**cfg.backend.options, "prompts": True})
    backend = DynamixelBackend(opts, cfg)
    r, w = os.pipe()
    try:
        with os.fdopen(r, "r") as rin:
            out = io.StringIO()
            backend._operator = Operator(stdin=rin, stdout=out)
            threading.Timer(0.3, lambda: os.write(w, b"s\n")).start()
            with pytest.raises(OperatorStop, match="declined the first motion"):
                asyncio.run(backend._confirm_first_motion())
            assert "support the arms, clear the workspace" in out.getvalue()
            backend._operator.close()
            backend._operator = Operator(yes=True, stdout=out)
            asyncio.run(backend._confirm_first_motion())  # --yes: confirmed, asked once only
            asyncio.run(backend._confirm_first_motion())
            assert len(backend._operator.history) == 1
            os.close(w)  # EOF ends the pipe reader before its file is closed
            w = -1
    finally:
        if w >= 0:
            os.close(w)
        backend.close()
