"""A run directory read back for reports: :class:`RunData` (config, rollouts, generations, optimiser
diagnostics) and the helpers that name its parameters (``flatten``, the joint patterns)."""

from __future__ import annotations

import json
import re
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hilrt.learn.rundir import RunDir

JOINT_PATTERNS: dict[str, str] = {
    "shoulder lift": r"lift|joint2|shoulder(?!.*pan)",
    "elbow": r"elbow|joint3",
    "wrist-1": r"wrist_?1|wrist-1|joint4",
}
PAN_PATTERN = r"pan|joint1"


def flatten(params: Any, prefix: str = "") -> dict[str, float]:
    """Scalar leaves of a decoded-parameter dict as ``"a.b" -> value``; vectors of ≤ 2 entries are indexed
    (``"start.0"``), longer vectors (DMP weights) are left out."""
    out: dict[str, float] = {}
    if isinstance(params, dict):
        for k, v in params.items():
            out.update(flatten(v, f"{prefix}.{k}" if prefix else str(k)))
    elif isinstance(params, list):
        if 0 < len(params) <= 2 and all(isinstance(v, int | float) for v in params):
            for i, v in enumerate(params):
                out[f"{prefix}.{i}"] = float(v)
    elif isinstance(params, bool):
        pass
    elif isinstance(params, int | float) and params is not None:
        out[prefix] = float(params)
    return out


def _joint_label(key: str) -> str:
    """``delay.joint3`` → ``elbow (delay.joint3)``: the seed's joint names beside the codec's."""
    for joint, pattern in JOINT_PATTERNS.items():
        if re.search(pattern, key, re.I):
            return f"{joint} ({key})"
    return key


def _match(keys: Iterable[str], pattern: str, *also: str) -> list[str]:
    return [k for k in keys if re.search(pattern, k, re.I) and all(re.search(a, k, re.I) for a in also)]


@dataclass
class RunData:
    """A run directory's records, ready to plot."""

    path: Path
    config: dict[str, Any]
    rollouts: list[dict[str, Any]]
    generations: list[dict[str, Any]]
    status: dict[str, Any]
    best: dict[str, Any] | None
    flat: list[dict[str, float]] = field(default_factory=list)

    @classmethod
    def load(cls, path: Path) -> RunData:
        import yaml

        rd = RunDir.open(path)
        rollouts = sorted(rd.rollouts(), key=lambda r: r["rollout_id"])
        best = json.loads(rd.best_path.read_text()) if rd.best_path.exists() else None
        data = cls(
            Path(path),
            yaml.safe_load(rd.config_path.read_text()),
            rollouts,
            rd.generations(),
            rd.status(),
            best,
        )
        data.flat = [flatten(r.get("params") or {}) for r in rollouts]
        return data

    @property
    def keys(self) -> list[str]:
        seen: dict[str, None] = {}
        for f in self.flat[:50]:
            seen.update(dict.fromkeys(f))
        return list(seen)

    def per_generation(self, key: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(generation, mean, std) of one flat parameter over each generation's rollouts."""
        by: dict[int, list[float]] = {}
        for r, f in zip(self.rollouts, self.flat, strict=True):
            if key in f:
                by.setdefault(int(r["generation"]), []).append(f[key])
        g = np.array(sorted(by))
        return g, np.array([np.mean(by[i]) for i in g]), np.array([np.std(by[i]) for i in g])

    def label(self) -> str:
        opt = (self.config.get("optimizer") or {}).get("name", "?")
        return f"{self.config.get('name', self.path.name)} · {opt}"


def best_so_far(run: RunData) -> np.ndarray:
    """Best cost so far per generation, shape (n_generations,)."""
    return np.minimum.accumulate(np.array([g["cost_best"] for g in run.generations], dtype=float))
