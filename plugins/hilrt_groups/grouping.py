"""Which parameters form a GrouPS group, from the codec's group structure.

The optimiser context's ``groups`` maps names to parameter indices. Names are split into tokens on ``/``,
``.`` or ``:``; a token that is a side (``left``/``right``) says which arm, the rest says which joint (or
slice). E.g. the per-arm codec may give ``{"left/joint2": [...], "left/joint3": [...], "right/joint2": ...}``
or just ``{"left": [...], "right": [...]}``; the mirrored codec ``{"joint2": [...], "joint3": [...], ...}``.

Modes (config ``groups``):
- ``arm``: one group per side (needs side tokens: the per-arm codec).
- ``joint``: one group per joint/slice name with the side removed, kept apart per side, i.e. per arm and
  joint on the per-arm codec ("left/joint2"), per joint on the mirrored one ("joint2").
- ``given``: the context's groups as they are.
- ``auto`` (default): ``arm`` when the names carry sides, else ``given``.
Indices not in any group form one more group, ``ungrouped``; with no groups at all, everything is one group.
"""

from __future__ import annotations

import re
from typing import Literal

import numpy as np

from hilrt.types import SIDES

__all__ = ["GroupMode", "resolve_groups"]

GroupMode = Literal["auto", "arm", "joint", "given"]

_SPLIT = re.compile(r"[/.:]")


def _side_and_rest(name: str) -> tuple[str | None, str]:
    tokens = [t for t in _SPLIT.split(name) if t]
    sides = [t for t in tokens if t in SIDES]
    rest = "/".join(t for t in tokens if t not in SIDES)
    return (sides[0] if sides else None), rest


def resolve_groups(
    groups: dict[str, np.ndarray], dim: int, mode: GroupMode = "auto"
) -> dict[str, np.ndarray]:
    """Group name → sorted parameter indices; disjoint, covering 0..dim-1, in a stable order.

    Raises ValueError when ``mode`` cannot be applied to these names or groups overlap.

    >>> g = {"left/joint2": [0, 1], "left/joint3": [2], "right/joint2": [3, 4], "right/joint3": [5]}
    >>> {k: v.tolist() for k, v in resolve_groups(g, 6, "arm").items()}
    {'left': [0, 1, 2], 'right': [3, 4, 5]}
    """
    seen = np.zeros(dim, dtype=int)
    for name, idx in groups.items():
        ia = np.asarray(idx, dtype=int).reshape(-1)
        if ia.size and (ia.min() < 0 or ia.max() >= dim):
            raise ValueError(f"group {name!r} has indices outside 0..{dim - 1}")
        np.add.at(seen, ia, 1)
    if np.any(seen > 1):
        raise ValueError(
            f"the codec's groups overlap at parameter(s) {np.flatnonzero(seen > 1).tolist()[:10]}"
        )

    parsed = {name: _side_and_rest(name) for name in groups}
    has_side = [side is not None for side, _ in parsed.values()]
    if mode == "auto":
        mode = "arm" if groups and all(has_side) else "given"
    if mode == "arm" and not (groups and all(has_side)):
        raise ValueError(
            "optimizer groups: arm needs groups named by side (left/right), as the per_arm codec gives; "
            f"got {sorted(groups) or 'none'}. The mirrored codec has one arm's parameters: use groups: joint"
        )
    if mode == "joint" and not all(rest for _, rest in parsed.values()):
        raise ValueError(
            f"optimizer groups: joint needs groups named by joint or slice; got {sorted(groups)}"
        )

    merged: dict[str, list[int]] = {}
    for name, idx in groups.items():
        side, rest = parsed[name]
        if mode == "arm":
            key = str(side)
        elif mode == "joint":
            key = rest if side is None else f"{side}/{rest}"
        else:
            key = name
        merged.setdefault(key, []).extend(np.asarray(idx, dtype=int).reshape(-1).tolist())
    out = {k: np.array(sorted(v), dtype=int) for k, v in merged.items() if v}
    rest_idx = np.flatnonzero(seen == 0)
    if rest_idx.size:
        out["ungrouped"] = rest_idx
    return out
