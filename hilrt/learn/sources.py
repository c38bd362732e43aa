"""Workers run the parent's code: a digest of the source files of the packages a run uses.

A process-pool worker (or a Ray actor) is a fresh interpreter that imports ``hilrt`` and the plugins from disk
when it starts, which may be tens of seconds — or, for a replacement worker, hours — after the parent
imported them. A file edited (and perhaps restored) in between gives the workers another program than the
parent's: rollouts with the same seed then differ between evaluators and between workers of one run, with
nothing in the records to say why. :func:`source_digest` hashes every ``.py`` file of the packages; the parent
puts it in the :class:`~hilrt.learn.episode.EpisodeSpec` and every worker compares it with the files it is about
to import (:func:`check_sources`), refusing to start on a difference.
"""

from __future__ import annotations

import hashlib
import importlib.util
from collections.abc import Iterable
from pathlib import Path

Digest = tuple[tuple[str, str], ...]
"""``(file, sha256)`` pairs, sorted; ``file`` is relative to the directory holding its top-level package."""


class SourcesChanged(RuntimeError):
    """A worker would import source files that differ from the parent's (edited during the run)."""

    exit_code = 2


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


def source_digest(packages: Iterable[str]) -> Digest:
    """sha256 of every ``.py`` file of ``packages`` as they are on disk now (≈ 30 ms for ``hilrt``)."""
    out: list[tuple[str, str]] = []
    for package in packages:
        for name, f in _files(package):
            try:
                data = f.read_bytes()
            except OSError:  # removed while we looked: a difference like any other
                data = b"<unreadable>"
            out.append((name, hashlib.sha256(data).hexdigest()))
    return tuple(sorted(out))


def differences(expected: Digest, actual: Digest) -> list[str]:
    """Files added, removed or changed between two digests, sorted."""
    a, b = dict(expected), dict(actual)
    return sorted(f for f in a.keys() | b.keys() if a.get(f) != b.get(f))


def check_sources(expected: Digest, where: str) -> None:
    """Raise :class:`SourcesChanged` if the files on disk are not the ``expected`` ones (empty: no check)."""
    if not expected:
        return
    packages = sorted({f.split("/", 1)[0].removesuffix(".py") for f, _ in expected})
    changed = differences(expected, source_digest(packages))
    if changed:
        shown = ", ".join(changed[:5]) + (f" and {len(changed) - 5} more" if len(changed) > 5 else "")
        raise SourcesChanged(
            f"{where}: the source files differ from the ones the run started with ({shown}); a worker "
            "started now would run other code than the others (was a file edited during the run?). "
            "Restore the files or start the run again."
        )
