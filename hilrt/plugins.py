"""Plugin hook specifications and the plugin manager (pluggy, entry-point group ``hilrt``).

A plugin is a module that implements one or more of the hooks below, each returning a list of
:class:`PluginSpec`. The manager loads every module registered under the entry-point group ``hilrt``
(the core's own built-ins arrive the same way, through ``hilrt.learn.builtin``), so the core never imports
a plugin by name and a third-party package adds an optimiser by shipping an entry point::

    # pyproject.toml of the third-party package
    [project.entry-points.hilrt]
    my_es = "my_es_plugin"

    # my_es_plugin/__init__.py
    from hilrt.plugins import PluginSpec, hookimpl

    @hookimpl
    def hilrt_optimizers():
        return [PluginSpec(kind="optimizer", name="my_es", factory=MyES, config_model=MyESConfig)]

Factories are called as ``factory(options, **context)`` where ``options`` is an instance of the plugin's
``config_model`` (validated from the experiment section) and ``context`` holds what that kind needs
(documented per hook below and in docs/architecture.md).
"""

from __future__ import annotations

import argparse
import importlib
import importlib.metadata as md
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any, Literal

import pluggy
from pydantic import BaseModel, ConfigDict

from hilrt import sources

PROJECT = "hilrt"
ENTRY_POINT_GROUP = "hilrt"

hookspec = pluggy.HookspecMarker(PROJECT)
hookimpl = pluggy.HookimplMarker(PROJECT)

Kind = Literal["optimizer", "backend", "camera", "tracker", "evaluator", "reward"]
KINDS: tuple[Kind, ...] = ("optimizer", "backend", "camera", "tracker", "evaluator", "reward")


class NoOptions(BaseModel):
    """Config model of a plugin that takes no options."""

    model_config = ConfigDict(extra="forbid")


class NotBuiltError(RuntimeError):
    """A registered plugin whose capability has not been built yet. ``str()`` is meant for users."""

    exit_code = 3


class UnknownPluginError(LookupError):
    """No installed plugin of that kind has that name. ``str()`` lists the installed ones."""

    exit_code = 2


@dataclass(frozen=True)
class PluginSpec:
    """One thing a plugin provides.

    Attributes:
        kind: one of :data:`KINDS`.
        name: the name configs use (``optimizer: {name: cmaes}``).
        factory: ``factory(options, **context) -> object``.
        config_model: pydantic model of the options (``extra="forbid"``); :class:`NoOptions` by default.
        description: one line for ``hilrt plugins``.
        available: False when the capability is registered but not built yet; creating it raises
            :class:`NotBuiltError` with ``status`` as the explanation.
        status: why it is not available (shown by ``hilrt plugins`` and at run time).
    """

    kind: Kind
    name: str
    factory: Callable[..., Any] | None
    config_model: type[BaseModel] = NoOptions
    description: str = ""
    available: bool = True
    status: str = ""


@dataclass(frozen=True)
class BenchSpec:
    """One benchmark, run as ``hilrt bench NAME`` (returned by the ``hilrt_benchmarks`` hook).

    Attributes:
        name: the subcommand (``hilrt bench NAME``).
        description: one line for the listing of ``hilrt bench``.
        add_arguments: ``add_arguments(parser)`` adds the benchmark's options to its own parser.
        main: ``main(args) -> int`` runs it with the parsed options and returns the exit code.

    Use :func:`lazy_benchmark` so that listing benchmarks does not import what each one measures.
    """

    name: str
    description: str
    add_arguments: Callable[[argparse.ArgumentParser], None]
    main: Callable[[argparse.Namespace], int]


def lazy_benchmark(name: str, description: str, module: str) -> BenchSpec:
    """A :class:`BenchSpec` whose ``add_arguments``/``main`` are those of ``module``, imported on first use."""

    def add_arguments(parser: argparse.ArgumentParser) -> None:
        importlib.import_module(module).add_arguments(parser)

    def main(args: argparse.Namespace) -> int:
        return int(importlib.import_module(module).main(args) or 0)

    add_arguments.__module__ = main.__module__ = module
    return BenchSpec(name, description, add_arguments, main)


@dataclass(frozen=True)
class BenchInfo:
    """A :class:`BenchSpec` with the plugin that provides it, for ``hilrt bench``."""

    spec: BenchSpec
    plugin: str
    version: str


@dataclass(frozen=True)
class PluginInfo:
    """A :class:`PluginSpec` with where it came from, for listings."""

    spec: PluginSpec
    plugin: str
    module: str
    version: str


class HilrtSpec:
    """Hook specifications: one per plugin kind. Each returns a list of :class:`PluginSpec`."""

    @hookspec
    def hilrt_optimizers(self) -> list[PluginSpec]:  # type: ignore[empty-body]
        """Optimisers. Context: ``x0`` (array, shape (d,), normalised initial vector), ``lower``/``upper``
        (arrays, shape (d,), normalised bounds), ``groups`` (dict group name → parameter indices),
        ``seed`` (int). Returns an :class:`hilrt.learn.optimizer.Optimizer`."""

    @hookspec
    def hilrt_backends(self) -> list[PluginSpec]:  # type: ignore[empty-body]
        """Backends (simulators, robots). Context: ``experiment`` (ExperimentConfig), ``seed`` (int).
        Returns a :class:`hilrt.runtime.backend.Backend`."""

    @hookspec
    def hilrt_cameras(self) -> list[PluginSpec]:  # type: ignore[empty-body]
        """Cameras. Context: ``experiment``. Returns a :class:`hilrt.runtime.sensors.Camera`."""

    @hookspec
    def hilrt_trackers(self) -> list[PluginSpec]:  # type: ignore[empty-body]
        """Ball trackers. Context: ``experiment``. Returns a :class:`hilrt.runtime.sensors.Tracker`."""

    @hookspec
    def hilrt_evaluators(self) -> list[PluginSpec]:  # type: ignore[empty-body]
        """Evaluators. Context: ``experiment``, ``manager`` (this PluginManager), ``workers`` (int | None).
        Returns a :class:`hilrt.learn.evaluator.Evaluator`."""

    @hookspec
    def hilrt_rewards(self) -> list[PluginSpec]:  # type: ignore[empty-body]
        """Rewards. Context: ``experiment``. Returns ``reward(trail, task) -> RewardValue``."""


_HOOKS: dict[Kind, str] = {
    "optimizer": "hilrt_optimizers",
    "backend": "hilrt_backends",
    "camera": "hilrt_cameras",
    "tracker": "hilrt_trackers",
    "evaluator": "hilrt_evaluators",
    "reward": "hilrt_rewards",
}


class PluginManager:
    """Loads plugins from entry points (and explicitly registered modules) and creates what they provide.

    >>> pm = PluginManager.default()  # doctest: +SKIP
    >>> sorted(pm.names("optimizer"))  # doctest: +SKIP
    ['cmaes', 'groups', 'power', 'random']
    """

    def __init__(self, load_entry_points: bool = True) -> None:
        self._pm = pluggy.PluginManager(PROJECT)
        self._pm.add_hookspecs(HilrtSpec)
        self._origin: dict[int, tuple[str, str, str]] = {}
        self._cache: dict[Kind, dict[str, PluginInfo]] | None = None
        self._shared = False
        self.load_errors: list[str] = []
        if load_entry_points:
            self._load_entry_points()

    _default: PluginManager | None = None

    @classmethod
    def default(cls) -> PluginManager:
        """The process-wide manager with every installed plugin loaded (created on first use).

        It is shared, so it is read-only: :meth:`register` on it raises, and code that adds plugins by hand
        makes its own ``PluginManager()`` (or uses :meth:`including`) and passes it on as ``manager=``.
        """
        if cls._default is None:
            cls._default = cls()
            cls._default._shared = True
        return cls._default

    def including(self, plugins: Iterable[object]) -> PluginManager:
        """This manager with ``plugins`` registered as well; for the shared default, a new manager instead."""
        missing = [p for p in plugins if not self._pm.is_registered(p)]
        if not missing:
            return self
        pm = PluginManager() if self._shared else self
        for plugin in missing:
            pm.register(plugin)
        return pm

    def _load_entry_points(self) -> None:
        for ep in md.entry_points(group=ENTRY_POINT_GROUP):
            try:
                module = ep.load()
            except Exception as exc:  # a broken third-party plugin must not take the CLI down
                self.load_errors.append(f"plugin {ep.name!r} ({ep.value}) failed to load: {exc}")
                continue
            dist = ep.dist
            version = dist.version if dist is not None else "?"
            self.register(module, name=ep.name, version=version)

    def register(self, plugin: object, name: str | None = None, version: str = "?") -> None:
        """Register a plugin module or object by hand (tests, notebooks)."""
        name = name or getattr(plugin, "__name__", repr(plugin))
        if self._pm.is_registered(plugin):
            return
        if self._shared:
            raise TypeError(
                "PluginManager.default() is shared by the whole process and read-only; register plugins on "
                "your own PluginManager() and pass it as manager="
            )
        self._pm.register(plugin, name=name)
        module = getattr(plugin, "__name__", type(plugin).__module__)
        self._origin[id(plugin)] = (name, module, version)
        # Its package's source files as just imported: what this process runs, for the workers to check
        # (hilrt.learn.sources); once per package and process.
        sources.remember([module])
        self._cache = None

    def _collect(self) -> dict[Kind, dict[str, PluginInfo]]:
        if self._cache is not None:
            return self._cache
        out: dict[Kind, dict[str, PluginInfo]] = {k: {} for k in KINDS}
        for kind, hook_name in _HOOKS.items():
            hook = getattr(self._pm.hook, hook_name)
            for impl in hook.get_hookimpls():
                specs = impl.function() or []
                plugin, module, version = self._origin.get(id(impl.plugin), (impl.plugin_name, "?", "?"))
                for spec in specs:
                    if spec.kind != kind:
                        raise TypeError(f"plugin {plugin!r} returned a {spec.kind} from {hook_name}")
                    # Later registrations win, so a user's plugin can shadow a built-in of the same name.
                    out[kind][spec.name] = PluginInfo(spec, plugin, module, version)
        self._cache = out
        return out

    def benchmarks(self) -> dict[str, BenchInfo]:
        """Every installed benchmark by name, sorted (a later registration shadows an earlier one)."""
        out: dict[str, BenchInfo] = {}
        for impl in self._pm.hook.hilrt_benchmarks.get_hookimpls():
            plugin, _module, version = self._origin.get(id(impl.plugin), (impl.plugin_name, "?", "?"))
            for spec in impl.function() or []:
                if not isinstance(spec, BenchSpec):
                    raise TypeError(f"plugin {plugin!r} returned {spec!r} from hilrt_benchmarks")
                out[spec.name] = BenchInfo(spec, plugin, version)
        return dict(sorted(out.items()))

    def names(self, kind: Kind) -> list[str]:
        """Names of the installed plugins of one kind, sorted."""
        return sorted(self._collect()[kind])

    def infos(self, kinds: Iterable[Kind] = KINDS) -> list[PluginInfo]:
        """Every provided thing, for ``hilrt plugins``."""
        c = self._collect()
        return [c[k][n] for k in kinds for n in sorted(c[k])]

    def get(self, kind: Kind, name: str) -> PluginSpec:
        """The spec of one plugin; :class:`UnknownPluginError` lists the installed ones."""
        found = self._collect()[kind].get(name)
        if found is None:
            installed = ", ".join(self.names(kind)) or "none"
            raise UnknownPluginError(f"unknown {kind} {name!r}; installed {kind}s: {installed}")
        return found.spec

    def create(
        self, kind: Kind, name: str, options: BaseModel | dict[str, Any] | None = None, **context: Any
    ) -> Any:
        """Validate ``options`` with the plugin's model (if a dict) and call its factory."""
        spec = self.get(kind, name)
        if not spec.available or spec.factory is None:
            raise NotBuiltError(f"{kind} {name!r} is registered but not built yet: {spec.status}")
        if options is None or isinstance(options, dict):
            options = spec.config_model.model_validate(options or {})
        return spec.factory(options, **context)
