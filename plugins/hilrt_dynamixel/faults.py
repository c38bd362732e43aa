"""Named bus faults for the emulator: :func:`parse_fault` and :class:`FaultSpec`.

One spec per fault, the same text on the command line (``hilrt dxl emulate --fault SPEC``) and in a config
(``backend.left.faults: [SPEC, …]``). An optional ``@S`` suffix starts the fault S seconds after the emulator
started (``silent:3@2.5``).

| spec | effect |
|---|---|
| ``drop:P`` | each reply is lost with probability P |
| ``crc:P`` | each reply's CRC is corrupted with probability P |
| ``short:P`` | each reply loses half its data (a well-formed packet, valid CRC) with probability P |
| ``late:ID:MS`` | servo ID replies MS ms late (the thread keeps serving the bus meanwhile) |
| ``silent:ID`` | servo ID executes instructions but never replies (unplugged status line); ``silent:all`` |
| ``hwerror:ID:BIT`` | servo ID raises Hardware Error Status bit BIT (0-5 or a name: ``overload``, …): torque off, Alert |
| ``noise:B`` | B random bytes per second appear on the line |

>>> parse_fault("late:3:20")
FaultSpec(kind='late', p=0.0, id=3, ms=20.0, bit=0, rate=0.0, after=0.0)
>>> parse_fault("hwerror:2:overload@1.5").bit, parse_fault("hwerror:2:overload@1.5").after
(5, 1.5)
"""

from __future__ import annotations

from dataclasses import dataclass

from hilrt_dynamixel.protocol import HARDWARE_ERRORS

KINDS = ("drop", "crc", "short", "late", "silent", "hwerror", "noise")
ALL = -1
"""``FaultSpec.id`` of ``silent:all``."""


class FaultSpecError(ValueError):
    """A fault spec that does not parse; ``str()`` is meant for users."""


@dataclass(frozen=True)
class FaultSpec:
    """One parsed fault (see the module docstring). Unused fields keep their defaults."""

    kind: str
    p: float = 0.0
    id: int | None = None
    ms: float = 0.0
    bit: int = 0
    rate: float = 0.0
    after: float = 0.0

    def __str__(self) -> str:
        body = {
            "drop": f"{self.p:g}",
            "crc": f"{self.p:g}",
            "short": f"{self.p:g}",
            "late": f"{self.id}:{self.ms:g}",
            "silent": "all" if self.id == ALL else f"{self.id}",
            "hwerror": f"{self.id}:{self.bit}",
            "noise": f"{self.rate:g}",
        }[self.kind]
        return f"{self.kind}:{body}" + (f"@{self.after:g}" if self.after else "")


_USAGE = (
    "drop:P, crc:P, short:P, late:ID:MS, silent:ID, hwerror:ID:BIT, noise:BYTES_PER_S (optionally @SECONDS)"
)


def _num(text: str, what: str, spec: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise FaultSpecError(f"fault {spec!r}: {what} {text!r} is not a number ({_USAGE})") from None


def _id(text: str, spec: str, allow_all: bool = False) -> int:
    if allow_all and text == "all":
        return ALL
    try:
        i = int(text)
    except ValueError:
        raise FaultSpecError(f"fault {spec!r}: servo id {text!r} is not an integer 0..252") from None
    if not 0 <= i <= 252:
        raise FaultSpecError(f"fault {spec!r}: servo id {i} is not in 0..252")
    return i


def _prob(text: str, spec: str) -> float:
    p = _num(text, "probability", spec)
    if not 0.0 <= p <= 1.0:
        raise FaultSpecError(f"fault {spec!r}: probability {p:g} is not in 0..1")
    return p


def _bit(text: str, spec: str) -> int:
    names = {name.replace(" ", "_"): bit for bit, name in HARDWARE_ERRORS.items()}
    if text in names:
        return names[text]
    try:
        b = int(text)
    except ValueError:
        b = -1
    if b not in HARDWARE_ERRORS:
        choices = ", ".join(f"{b} {n}" for b, n in HARDWARE_ERRORS.items())
        raise FaultSpecError(f"fault {spec!r}: hardware error bit {text!r}; use one of {choices}")
    return b


def parse_fault(spec: str) -> FaultSpec:
    """Parse one spec; :class:`FaultSpecError` with a message naming the accepted forms."""
    text = spec.strip()
    body, _, at = text.partition("@")
    after = _num(at, "start time", spec) if at else 0.0
    if after < 0:
        raise FaultSpecError(f"fault {spec!r}: start time must be ≥ 0")
    kind, *args = body.split(":")
    n_args = {"drop": 1, "crc": 1, "short": 1, "late": 2, "silent": 1, "hwerror": 2, "noise": 1}
    if kind not in n_args:
        raise FaultSpecError(f"unknown fault {spec!r}; faults are {_USAGE}")
    if len(args) != n_args[kind]:
        raise FaultSpecError(f"fault {spec!r}: {kind} takes {n_args[kind]} argument(s); faults are {_USAGE}")
    if kind in ("drop", "crc", "short"):
        return FaultSpec(kind, p=_prob(args[0], spec), after=after)
    if kind == "late":
        ms = _num(args[1], "delay", spec)
        if not 0 <= ms <= 10_000:
            raise FaultSpecError(f"fault {spec!r}: delay {ms:g} ms is not in 0..10000")
        return FaultSpec(kind, id=_id(args[0], spec), ms=ms, after=after)
    if kind == "silent":
        return FaultSpec(kind, id=_id(args[0], spec, allow_all=True), after=after)
    if kind == "hwerror":
        return FaultSpec(kind, id=_id(args[0], spec), bit=_bit(args[1], spec), after=after)
    rate = _num(args[0], "rate", spec)
    if not 0 < rate <= 1e6:
        raise FaultSpecError(f"fault {spec!r}: noise rate {rate:g} bytes/s is not in (0, 1e6]")
    return FaultSpec(kind, rate=rate, after=after)


def parse_faults(specs: list[str] | tuple[str, ...]) -> list[FaultSpec]:
    return [parse_fault(s) for s in specs]


__all__ = ["ALL", "KINDS", "FaultSpec", "FaultSpecError", "parse_fault", "parse_faults"]
