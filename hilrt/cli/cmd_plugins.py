"""``hilrt plugins``: what is installed (name, kind, version, module, status)."""

from __future__ import annotations

import argparse
import json

from hilrt.cli.common import plugin_manager
from hilrt.plugins import KINDS


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("plugins", help="list installed plugins (name, kind, version, module)")
    p.add_argument("--kind", choices=KINDS, help="only this kind")
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    pm = plugin_manager(args)
    infos = pm.infos([args.kind] if args.kind else KINDS)
    rows = [
        {
            "name": i.spec.name,
            "kind": i.spec.kind,
            "plugin": i.plugin,
            "version": i.version,
            "module": i.module,
            "status": "ok" if i.spec.available else i.spec.status,
            "description": i.spec.description,
        }
        for i in infos
    ]
    if args.json:
        print(json.dumps({"plugins": rows, "load_errors": pm.load_errors}, indent=2))
        return 0
    from rich.console import Console
    from rich.table import Table

    table = Table(title="hilrt plugins", title_justify="left")
    for col in ("name", "kind", "version", "module", "status"):
        table.add_column(col, overflow="fold")
    for r in rows:
        style = None if r["status"] == "ok" else "yellow"
        table.add_row(r["name"], r["kind"], r["version"], r["module"], r["status"], style=style)
    console = Console()
    console.print(table)
    for err in pm.load_errors:
        console.print(f"[red]{err}[/red]")
    return 0
