"""Named parameter layouts: the seed's 54 mirrored parameters and the 108 per-arm ones (seed §4.3).

A :class:`Layout` is a list of named slices with a kind (``delay``, ``pan``, ``start``, ``end``, ``weights``),
an arm (``both``, ``left``, ``right``) and a joint. The optimiser sees the *normalised* vector
x = p / scale (p: physical values, rad, s, DMP weights), so one unit of x is a sensible exploration step for
every slice; bounds come from the joint limits.

The ``offsets`` layout is the mirrored block (shared by both arms) followed by one block of offsets per arm
(``left.offset.…``, ``right.offset.…``): each arm's parameters are the shared ones plus its offsets, in the
mirrored (left arm's) frame, so the shared motion stays shared and an arm's offsets are a small asymmetric
correction.

Order of the mirrored layout (the seed's list): delays of the later throwing joints relative to the first
(``delay.joint3``, ``delay.joint4``), ``pan``, then ``start.jointK``/``end.jointK`` per throwing joint, then
``weights.jointK`` (n_basis each). The per-arm layout is the same block twice, prefixed ``left.`` and
``right.`` (the right arm's values are its own joint angles, not mirrored).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class SliceSpec:
    """One named slice of the parameter vector."""

    name: str
    kind: str  # delay | pan | start | end | weights
    arm: str  # both | left | right
    joint: str
    start: int
    stop: int

    @property
    def size(self) -> int:
        return self.stop - self.start

    @property
    def slice(self) -> slice:
        return slice(self.start, self.stop)


@dataclass
class Layout:
    """Slices of a parameter vector and the names of its entries."""

    specs: list[SliceSpec] = field(default_factory=list)

    @property
    def dim(self) -> int:
        return self.specs[-1].stop if self.specs else 0

    def add(self, name: str, kind: str, arm: str, joint: str, size: int) -> SliceSpec:
        s = SliceSpec(name, kind, arm, joint, self.dim, self.dim + size)
        self.specs.append(s)
        return s

    @property
    def slices(self) -> dict[str, slice]:
        return {s.name: s.slice for s in self.specs}

    def spec(self, name: str) -> SliceSpec:
        for s in self.specs:
            if s.name == name:
                return s
        raise KeyError(f"no slice {name!r}; slices: {', '.join(self.slices)}")

    @property
    def names(self) -> list[str]:
        out = []
        for s in self.specs:
            out += [s.name] if s.size == 1 else [f"{s.name}[{i}]" for i in range(s.size)]
        return out

    def groups_by(self, key: str) -> dict[str, np.ndarray]:
        """Parameter indices grouped by ``"arm"``, ``"joint"`` (arm.joint for per-arm layouts), ``"kind"`` or
        ``"slice"``. The pan belongs to joint1; a delay to the joint it delays."""
        if key not in ("arm", "joint", "kind", "slice"):
            raise ValueError(f"group key must be 'arm', 'joint', 'kind' or 'slice', not {key!r}")
        groups: dict[str, list[int]] = {}
        for s in self.specs:
            if key == "arm":
                g = s.arm
            elif key == "joint":
                g = s.joint if s.arm == "both" else f"{s.arm}.{s.joint}"
            elif key == "kind":
                g = s.kind
            else:
                g = s.name
            groups.setdefault(g, []).extend(range(s.start, s.stop))
        return {g: np.array(v, dtype=int) for g, v in groups.items()}


OFFSET_PREFIX = "offset."
"""Infix of the per-arm offset slices of the ``offsets`` codec: ``left.offset.start.joint2``."""


def build_layout(throwing: list[str], n_basis: int, arms: tuple[str, ...], offsets: bool = False) -> Layout:
    """The layout for these throwing joints; ``arms`` is ``("both",)`` (mirrored), ``("left", "right")``
    (per arm) or ``("both", "left", "right")`` with ``offsets`` (the shared block, then each arm's offsets
    from it, named ``left.offset.…``)."""
    lay = Layout()
    for arm in arms:
        pre = "" if arm == "both" else (f"{arm}.{OFFSET_PREFIX}" if offsets else f"{arm}.")
        for j in throwing[1:]:
            lay.add(f"{pre}delay.{j}", "delay", arm, j, 1)
        if "joint1" not in throwing:
            lay.add(f"{pre}pan", "pan", arm, "joint1", 1)
        for j in throwing:
            lay.add(f"{pre}start.{j}", "start", arm, j, 1)
            lay.add(f"{pre}end.{j}", "end", arm, j, 1)
        for j in throwing:
            lay.add(f"{pre}weights.{j}", "weights", arm, j, n_basis)
    return lay


def resolve_scale(spec: SliceSpec, default: float, overrides: dict[str, float]) -> float:
    """A slice's scale: the most specific override (full name, name without the arm, kind.joint, kind), else
    ``default``."""
    bare = spec.name.split(".", 1)[1] if spec.arm != "both" else spec.name
    for key in (spec.name, bare, f"{spec.kind}.{spec.joint}", spec.kind):
        if key in overrides:
            v = float(overrides[key])
            if not v > 0:
                raise ValueError(f"policy.scales[{key!r}] must be positive, not {v}")
            return v
    return default


def check_scale_keys(layout: Layout, overrides: dict[str, float]) -> None:
    """Reject ``policy.scales`` keys that match no slice (a typo would silently do nothing)."""
    known = set()
    for s in layout.specs:
        bare = s.name.split(".", 1)[1] if s.arm != "both" else s.name
        known |= {s.name, bare, f"{s.kind}.{s.joint}", s.kind}
    bad = sorted(set(overrides) - known)
    if bad:
        raise ValueError(
            f"policy.scales has unknown key(s) {', '.join(bad)}; known: {', '.join(sorted(known))}"
        )
