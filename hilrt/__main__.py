"""``python -m hilrt`` runs the CLI."""

from hilrt.cli import run

run()
