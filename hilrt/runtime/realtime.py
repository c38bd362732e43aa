"""Real-time scheduling for the thread that runs the control loop (opt-in, Linux).

ros2_control runs its controller manager under ``SCHED_FIFO`` (priority 50 by default) so that ordinary
processes cannot delay a tick. :func:`set_realtime_priority` does the same for the calling thread (the event
loop's); threads it starts afterwards inherit it. It needs root or ``CAP_SYS_NICE`` (or an ``rtprio`` limit in
``/etc/security/limits.conf``). The kernel's RT throttling (``sched_rt_runtime_us``, 95 % by default) keeps a
runaway loop from locking a core for good.
"""

from __future__ import annotations

import os

from hilrt.config import ConfigError


def set_realtime_priority(priority: int) -> None:
    """Put the calling thread under ``SCHED_FIFO`` at ``priority`` (1–99); ``0`` restores ``SCHED_OTHER``.

    Raises:
        ConfigError: the platform or the process's privileges do not allow it.
    """
    if not hasattr(os, "sched_setscheduler"):
        raise ConfigError("real-time scheduling is not available on this platform")
    if not 0 <= priority <= 99:
        raise ConfigError(f"real-time priority must be 0..99, not {priority}")
    policy = os.SCHED_FIFO if priority > 0 else os.SCHED_OTHER
    try:
        os.sched_setscheduler(0, policy, os.sched_param(priority))
    except PermissionError:
        raise ConfigError(
            f"no permission for SCHED_FIFO priority {priority}: run as root, grant CAP_SYS_NICE, or set an rtprio limit"
        ) from None
