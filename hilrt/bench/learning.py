"""Sample efficiency over seeds (first hoop, success rate) of the optimisers on the hoop task: many minutes.

The study lives in the checkout's ``tools/bench_learning.py`` (its own options: ``hilrt bench learning --help``
prints them); this module runs it from the working directory so it is reachable as ``hilrt bench learning``.
"""

from __future__ import annotations

import argparse
import runpy
from pathlib import Path

from hilrt.cli import CLIError

SCRIPT = Path("tools") / "bench_learning.py"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    # Every word (-h and --task included) goes to the script's own parser: no option is ours.
    parser.prefix_chars = "\x01"
    parser.add_argument("argv", nargs="*", help="options of tools/bench_learning.py")


def main(args: argparse.Namespace) -> int:
    if not SCRIPT.is_file():
        raise CLIError(f"{SCRIPT} is not here: run `hilrt bench learning` from the repository", exit_code=3)
    module = runpy.run_path(str(SCRIPT), run_name="bench_learning")
    return int(module["main"](list(args.argv)) or 0)
