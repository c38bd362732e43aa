"""The plugin manager: entry points, a third-party plugin, unknown names, not-built plugins."""

from __future__ import annotations

import types

import numpy as np
import pytest
from pydantic import BaseModel, ConfigDict

from hilrt.plugins import NotBuiltError, PluginManager, PluginSpec, UnknownPluginError, hookimpl


def test_entry_points_provide_the_five_plugins() -> None:
    pm = PluginManager()
    plugins = {i.plugin for i in pm.infos()}
    assert {"cmaes", "groups", "pybullet", "dynamixel", "vision", "builtin"} <= plugins
    assert not pm.load_errors


class _Opts(BaseModel):
    model_config = ConfigDict(extra="forbid")
    step: float = 0.1


class _Walker:
    """A throwaway optimiser: enough of the Optimizer protocol to be created and asked."""

    popsize = 3

    def __init__(self, options: _Opts, *, x0: np.ndarray, seed: int, **_: object) -> None:
        self.rng = np.random.default_rng(seed)
        self.x = np.asarray(x0, float)
        self.step = options.step

    def ask(self) -> np.ndarray:
        return self.x + self.step * self.rng.standard_normal((self.popsize, self.x.size))


def test_a_third_party_optimizer_registers_without_touching_the_repo() -> None:
    mod = types.ModuleType("third_party_walker")

    @hookimpl
    def hilrt_optimizers() -> list[PluginSpec]:
        return [PluginSpec(kind="optimizer", name="walker", factory=_Walker, config_model=_Opts)]

    mod.hilrt_optimizers = hilrt_optimizers  # type: ignore[attr-defined]
    pm = PluginManager()
    assert "walker" not in pm.names("optimizer")
    pm.register(mod, version="9.9")
    assert "walker" in pm.names("optimizer")
    opt = pm.create("optimizer", "walker", {"step": 0.5}, x0=np.zeros(4), seed=3)
    assert opt.ask().shape == (3, 4)
    info = next(i for i in pm.infos(["optimizer"]) if i.spec.name == "walker")
    assert info.version == "9.9" and info.module == "third_party_walker"


def test_options_are_validated_by_the_plugins_model() -> None:
    mod = types.ModuleType("tp")
    mod.hilrt_optimizers = hookimpl(lambda: [PluginSpec("optimizer", "w2", _Walker, _Opts)])  # type: ignore[attr-defined]
    pm = PluginManager(load_entry_points=False)
    pm.register(mod)
    with pytest.raises(Exception, match="stepp"):
        pm.create("optimizer", "w2", {"stepp": 1}, x0=np.zeros(2), seed=0)


def test_unknown_name_lists_installed() -> None:
    pm = PluginManager()
    with pytest.raises(UnknownPluginError) as e:
        pm.get("backend", "gazebo")
    assert "pybullet" in str(e.value)


def test_not_built_plugin_says_so() -> None:
    mod = types.ModuleType("later")
    mod.hilrt_trackers = hookimpl(  # type: ignore[attr-defined]
        lambda: [PluginSpec("tracker", "soon", None, available=False, status="not built yet (issue #9)")]
    )
    pm = PluginManager(load_entry_points=False)
    pm.register(mod)
    with pytest.raises(NotBuiltError, match="issue #9"):
        pm.create("tracker", "soon")


def test_a_plugin_returning_the_wrong_kind_is_an_error() -> None:
    mod = types.ModuleType("confused")
    mod.hilrt_cameras = hookimpl(lambda: [PluginSpec("tracker", "x", None)])  # type: ignore[attr-defined]
    pm = PluginManager(load_entry_points=False)
    pm.register(mod)
    with pytest.raises(TypeError, match="confused"):
        pm.names("camera")


def test_the_shared_default_manager_is_read_only() -> None:
    """A test (or library code) that registered on the process-wide manager leaked into every later user."""
    mod = types.ModuleType("leaky")
    mod.hilrt_trackers = hookimpl(lambda: [PluginSpec("tracker", "leaky", None)])  # type: ignore[attr-defined]
    default = PluginManager.default()
    with pytest.raises(TypeError, match="read-only"):
        default.register(mod)
    assert "leaky" not in default.names("tracker")
    own = default.including([mod])
    assert own is not default and "leaky" in own.names("tracker") and "leaky" not in default.names("tracker")
    assert own.including([mod]) is own  # already there: the same manager
