"""Shared helpers of the learning tests: the fake parts and plugins of :mod:`hilrt.learn.fakes`."""

from __future__ import annotations

import hilrt.learn.fakes as fakes
from hilrt.learn.episode import Parts
from hilrt.plugins import PluginManager

PARTS = Parts(policy=fakes.FakePolicy.from_config, runtime=fakes.fake_runtime)
"""The fake policy and runtime, for runners and evaluators (picklable by reference)."""


def fake_manager() -> PluginManager:
    """The default plugin manager with the fake plugins registered."""
    pm = PluginManager.default()
    pm.register(fakes)
    return pm
