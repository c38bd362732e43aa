"""Shared helpers of the learning tests: the fake parts and plugins of :mod:`hilrt.testing.fakes` and the
faulty backend of :mod:`tests.fakes`."""

from __future__ import annotations

import hilrt.testing.fakes as fakes
import tests.fakes as test_fakes
from hilrt.plugins import PluginManager

PARTS = fakes.PARTS
"""The fake policy and runtime, for runners and evaluators (picklable by reference)."""


def fake_manager() -> PluginManager:
    """A plugin manager of its own (never the shared default) with the installed and the fake plugins."""
    pm = PluginManager()
    pm.register(fakes)
    pm.register(test_fakes)
    return pm
