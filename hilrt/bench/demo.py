"""Which demonstration a benchmark fits when the user names none."""

from __future__ import annotations

from pathlib import Path

from hilrt.cli import CLIError

# Relative to the working directory, as the shipped configs' `demonstration.path` is relative to the config:
# benchmarks run from a checkout, and an installed package carries no data directory to fall back on.
SHIPPED = Path("data") / "demo_throw.csv"


def demonstration(path: Path | None) -> Path:
    """``path`` if given, else the shipped demonstration under the working directory; exit 2 if neither exists."""
    cand = path if path is not None else SHIPPED
    if not cand.is_file():
        hint = "" if path is not None else " (run from the repository, or pass --demo FILE)"
        raise CLIError(f"no demonstration at {cand}{hint}", exit_code=2)
    return cand
