"""Workers run the parent's code: a digest of the source files of the packages a run uses.

A process-pool worker (or a Ray actor) is a fresh interpreter that imports ``hilrt`` and the plugins from disk
when it starts, which may be tens of seconds — or, for a replacement worker, hours — after the parent
imported them. A file edited (and perhaps restored) in between gives the workers another program than the
parent's: rollouts with the same seed then differ between evaluators and between workers of one run, with
nothing in the records to say why. :mod:`hilrt.sources` hashes every ``.py`` file of the packages when the
plugins are loaded (the files as this process imported them); the parent puts that digest in the
:class:`~hilrt.learn.episode.EpisodeSpec` and every worker compares it with the files it is about to import
(:func:`check_sources`), refusing to start on a difference.
"""

from __future__ import annotations

from hilrt.sources import Digest, differences, loaded_digest, source_digest, top_packages

__all__ = [
    "Digest",
    "SourcesChanged",
    "check_sources",
    "differences",
    "loaded_digest",
    "source_digest",
    "top_packages",
]


class SourcesChanged(RuntimeError):
    """A worker would import source files that differ from the parent's (edited during the run)."""

    exit_code = 2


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
