"""``realtime.sched_slice``: the short EEVDF slice for the loop's thread while an execution runs on the wall clock.

The slice is read back with the test's own ``sched_getattr`` (not the module's), in the thread that set it. No
timing is asserted: only that the kernel holds the asked slice inside the block and its default after it.
"""

from __future__ import annotations

import ctypes
import os
import platform
import struct
import sys
import threading

import pytest
from pydantic import ValidationError

from hilrt.config.schema import RuntimeConfig
from hilrt.runtime import IdealArm, Runtime, WallClock, realtime
from hilrt.runtime.plans import swing_plan
from hilrt.types import SIDES
from tests.runtime_helpers import setup

_NR_GETATTR = {"x86_64": 315, "aarch64": 275}.get(platform.machine())
_ATTR = struct.Struct("=IIQiIQQQII")  # struct sched_attr, SCHED_ATTR_SIZE_VER1


def _attr() -> tuple[int, int]:
    """(policy, sched_runtime in ns) of the calling thread, by the ``sched_getattr`` syscall."""
    libc = ctypes.CDLL(None, use_errno=True)
    buf = ctypes.create_string_buffer(_ATTR.size)
    assert libc.syscall(_NR_GETATTR, 0, buf, _ATTR.size, 0) == 0, os.strerror(ctypes.get_errno())
    a = _ATTR.unpack(buf.raw)
    return a[1], a[5]


def _slice_ns() -> int:
    return _attr()[1]


def _kernel_takes_a_slice() -> bool:
    if _NR_GETATTR is None or not sys.platform.startswith("linux"):
        return False
    with realtime.sched_slice(1e-4) as took:
        return took


pytestmark = pytest.mark.skipif(
    not _kernel_takes_a_slice(), reason="needs Linux >= 6.12 (EEVDF custom slices) on x86_64 or aarch64"
)


def _in_thread(fn):
    """Run ``fn`` in a fresh thread (its scheduling attributes are its own); its result or its exception."""
    out: dict[str, object] = {}

    def run() -> None:
        try:
            out["value"] = fn()
        except BaseException as e:  # re-raised in the caller
            out["error"] = e

    t = threading.Thread(target=run)
    t.start()
    t.join()
    if "error" in out:
        raise out["error"]  # type: ignore[misc]
    return out["value"]


def test_sets_the_slice_inside_the_block_and_the_default_after() -> None:
    default = _slice_ns()
    assert default > 100_000  # the kernel's base slice (1.4 ms here), longer than what we ask
    with realtime.sched_slice(2e-4) as took:
        assert took is True
        assert _slice_ns() == 200_000
    assert _slice_ns() == default


def test_restores_the_default_after_an_exception() -> None:
    default = _slice_ns()
    with pytest.raises(KeyError), realtime.sched_slice(1e-4):
        assert _slice_ns() == 100_000
        raise KeyError("boom")
    assert _slice_ns() == default


def test_nested_blocks_share_the_first_slice_until_the_last_closes() -> None:
    default = _slice_ns()
    with realtime.sched_slice(1e-4) as outer:
        with realtime.sched_slice(5e-3) as inner:
            assert outer and inner
            assert _slice_ns() == 100_000  # the first block's slice, not the inner one's
        assert _slice_ns() == 100_000
    assert _slice_ns() == default
    # Two executions on one loop end in any order: the slice lasts until the last block closes.
    a, b = realtime.sched_slice(1e-4), realtime.sched_slice(1e-4)
    a.__enter__()
    b.__enter__()
    a.__exit__(None, None, None)
    assert _slice_ns() == 100_000
    b.__exit__(None, None, None)
    assert _slice_ns() == default


def test_none_yields_false_and_changes_nothing() -> None:
    default = _slice_ns()
    for seconds in (None, 0.0):
        with realtime.sched_slice(seconds) as took:
            assert took is False
            assert _slice_ns() == default
        assert _slice_ns() == default


def test_what_changes_inside_the_block_is_kept() -> None:
    def nice_inside() -> tuple[int, int, int, int]:
        tid = threading.get_native_id()
        n0 = os.getpriority(os.PRIO_PROCESS, tid)
        with realtime.sched_slice(1e-4):
            os.setpriority(os.PRIO_PROCESS, tid, n0 + 3)  # raising nice needs no privileges
        return n0, os.getpriority(os.PRIO_PROCESS, tid), _slice_ns(), _attr()[0]

    def batch_inside() -> tuple[int, int]:
        with realtime.sched_slice(1e-4):
            os.sched_setscheduler(0, os.SCHED_BATCH, os.sched_param(0))
            inside = _slice_ns()
        return _attr()[0], _slice_ns() - inside

    default = _slice_ns()
    n0, n1, ns, policy = _in_thread(nice_inside)
    assert (n1, ns, policy) == (n0 + 3, default, os.SCHED_OTHER)  # the nice set inside stays; slice restored
    policy, change = _in_thread(batch_inside)
    assert (policy, change) == (os.SCHED_BATCH, 0)  # moved to another policy inside: left as it is


def test_unsupported_platform_yields_false_and_changes_nothing(monkeypatch: pytest.MonkeyPatch) -> None:
    default = _slice_ns()
    with monkeypatch.context() as m:
        m.setattr(realtime.platform, "machine", lambda: "sparc64")
        with realtime.sched_slice(1e-4) as took:
            assert took is False
            assert _slice_ns() == default
    with monkeypatch.context() as m:
        m.setattr(realtime.sys, "platform", "darwin")
        with realtime.sched_slice(1e-4) as took:
            assert took is False
            assert _slice_ns() == default
    assert _slice_ns() == default


def test_a_sched_fifo_thread_is_left_alone() -> None:
    def fifo() -> tuple[tuple[int, int], bool, tuple[int, int], tuple[int, int]]:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(1))
        except PermissionError:
            pytest.skip("SCHED_FIFO needs root or CAP_SYS_NICE")
        before = _attr()
        with realtime.sched_slice(1e-4) as took:
            inside = _attr()
        return before, took, inside, _attr()

    before, took, inside, after = _in_thread(fifo)
    assert before[0] == os.SCHED_FIFO
    assert took is False
    assert inside == before == after  # still SCHED_FIFO, its attributes untouched


def test_config_bounds() -> None:
    assert RuntimeConfig().sched_slice == 1e-4
    assert RuntimeConfig(sched_slice=None).sched_slice is None
    assert RuntimeConfig(sched_slice=0.1).sched_slice == 0.1
    for bad in (0.0, 5e-5, 0.11, -1e-3):
        with pytest.raises(ValidationError):
            RuntimeConfig(sched_slice=bad)


def _slice_at_each_read(arm) -> list[int]:
    """The calling thread's slice, appended at each of ``arm``'s reads (inside the execution)."""
    seen: list[int] = []
    read = arm.read

    async def reading():
        seen.append(_slice_ns())
        return await read()

    arm.read = reading
    return seen


async def test_execute_on_the_virtual_clock_never_touches_the_slice(monkeypatch: pytest.MonkeyPatch) -> None:
    calls: list[object] = []
    real = realtime._syscall
    monkeypatch.setattr(realtime, "_syscall", lambda *a: calls.append(a) or real(*a))
    default = _slice_ns()
    plan = swing_plan(duration=0.5)
    _clock, arms, rt = setup(plan, sched_slice=1e-4)
    seen = _slice_at_each_read(arms[SIDES[0]])
    r = await rt.execute(plan)
    assert r.ok
    assert rt.sched_slice_taken is False
    assert calls == []
    assert seen and set(seen) == {default}
    assert _slice_ns() == default


@pytest.mark.realtime
@pytest.mark.parametrize("slice_s", [1e-4, None])
async def test_execute_on_the_wall_clock_holds_the_slice_while_it_runs(slice_s: float | None) -> None:
    default = _slice_ns()
    plan = swing_plan(duration=0.3)
    clock = WallClock()
    arms = {s: IdealArm(s, clock, q0=plan.start(s)) for s in SIDES}
    cfg = RuntimeConfig(
        watchdog_missed_deadlines=10_000, barrier_timeout=2.0, goal_time_tolerance=2.0, sched_slice=slice_s
    )
    rt = Runtime(arms, clock, cfg)
    seen = _slice_at_each_read(arms[SIDES[0]])
    try:
        r = await rt.execute(plan)
    finally:
        clock.close()
    assert r.ok, r.faults
    assert rt.sched_slice_taken is (slice_s is not None)
    assert seen and set(seen) == {100_000 if slice_s else default}
    assert _slice_ns() == default
