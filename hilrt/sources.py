"""Digests of the source files of imported packages, taken when the plugins are loaded.

A process-pool worker (or a Ray actor) imports ``hilrt`` and the plugins from disk when it starts, maybe long
after the parent did (:mod:`hilrt.learn.sources` checks that it finds the parent's files). What the parent runs
is what it imported, so the digest it hands its workers is taken as early as possible: when a plugin manager
first registers a package's plugins (:func:`remember`, called by :class:`hilrt.plugins.PluginManager`), right
after the import, not when the evaluator is made, seconds (a demonstration fit) later.
"""

from __future__ import annotations

import hashlib
import importlib.util
import sys
import weakref
from collections.abc import Iterable
from pathlib import Path
from types import ModuleType

Digest = tuple[tuple[str, str], ...]
"""``(file, sha256)`` pairs, sorted; ``file`` is relative to the directory holding its top-level package."""


def top_packages(modules: Iterable[str]) -> tuple[str, ...]:
    """The sorted top-level package names of dotted module names, always with ``hilrt``.

    >>> top_packages(["hilrt_pybullet.backend", "hilrt.learn.builtin"])
    ('hilrt', 'hilrt_pybullet')
    """
    return tuple(sorted({"hilrt", *(m.split(".", 1)[0] for m in modules if m)}))


def _files(package: str) -> list[tuple[str, Path]]:
    """``(name, path)`` of the ``.py`` files of ``package`` (found on ``sys.path``, not imported); ``name`` is
    relative to the directory holding the package."""
    spec = importlib.util.find_spec(package)
    if spec is None:
        return []
    if spec.submodule_search_locations:  # a package (also a namespace package): every module below it
        roots = [Path(p) for p in spec.submodule_search_locations]
        return sorted((str(f.relative_to(r.parent)), f) for r in roots for f in r.rglob("*.py"))
    if spec.origin is None or not spec.origin.endswith(".py"):
        return []
    origin = Path(spec.origin)
    return [(origin.name, origin)]


def _digest(package: str) -> Digest:
    out: list[tuple[str, str]] = []
    for name, f in _files(package):
        try:
            data = f.read_bytes()
        except OSError:  # removed while we looked: a difference like any other
            data = b"<unreadable>"
        out.append((name, hashlib.sha256(data).hexdigest()))
    return tuple(out)


def source_digest(packages: Iterable[str]) -> Digest:
    """sha256 of every ``.py`` file of ``packages`` as they are on disk now (≈ 30 ms for ``hilrt``)."""
    return tuple(sorted(pair for package in packages for pair in _digest(package)))


# The digest of each imported top-level package, as its files were when it was first remembered; keyed by the
# module object, so a package imported again (a test's throwaway plugin) is hashed again.
_AT_LOAD: weakref.WeakKeyDictionary[ModuleType, Digest] = weakref.WeakKeyDictionary()


def remember(modules: Iterable[str]) -> None:
    """Take the digest of the top-level packages of ``modules`` (and ``hilrt``) that are imported and not
    remembered yet. Cheap once they are: a plugin manager calls it for every plugin it registers."""
    for package in top_packages(modules):
        module = sys.modules.get(package)
        if module is not None and module not in _AT_LOAD:
            _AT_LOAD[module] = _digest(package)


def loaded_digest(packages: Iterable[str]) -> Digest:
    """The digest of ``packages`` as remembered when they were loaded (:func:`remember`); packages not
    remembered (or not imported) are hashed now."""
    out: list[tuple[str, str]] = []
    for package in packages:
        module = sys.modules.get(package)
        known = _AT_LOAD.get(module) if module is not None else None
        out += known if known is not None else _digest(package)
    return tuple(sorted(out))


def differences(expected: Digest, actual: Digest) -> list[str]:
    """Files added, removed or changed between two digests, sorted."""
    a, b = dict(expected), dict(actual)
    return sorted(f for f in a.keys() | b.keys() if a.get(f) != b.get(f))
