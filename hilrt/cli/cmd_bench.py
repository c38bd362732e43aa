"""``hilrt bench [NAME [OPTIONS]]``: run one benchmark, or list every installed one.

Benchmarks come from the plugin hook ``hilrt_benchmarks`` (the core's own in :mod:`hilrt.bench`, a plugin's
beside its code); this module only parses arguments and dispatches. The plugin manager and a benchmark's
module are loaded only when ``hilrt bench`` runs, so the rest of the CLI does not pay for them.
"""

from __future__ import annotations

import argparse

from hilrt.cli import CLIError

_NO_PREFIX = "\x01"  # a prefix character nobody types: every word after `bench` reaches main() untouched


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "bench",
        help="benchmarks, each against a baseline (`hilrt bench` lists them)",
        description="Benchmarks, each measured against a baseline in the same run.",
        prefix_chars=_NO_PREFIX,
        add_help=False,
    )
    p.add_argument("argv", nargs="*", help=argparse.SUPPRESS)
    p.set_defaults(func=main)


def _listing(benchmarks: dict) -> str:
    width = max((len(n) for n in benchmarks), default=0)
    lines = [
        "usage: hilrt bench NAME [OPTIONS]   (hilrt bench NAME --help for its options)",
        "",
        "benchmarks:",
    ]
    for name, info in benchmarks.items():
        lines.append(f"  {name:{width}s}  {info.spec.description}  [{info.plugin}]")
    lines += ["", "Not tests: the figures depend on the machine and its load; compare the ratios."]
    return "\n".join(lines)


def main(args: argparse.Namespace) -> int:
    from hilrt.cli.common import plugin_manager

    benchmarks = plugin_manager(args).benchmarks()
    argv: list[str] = list(args.argv)
    if not argv:
        print(_listing(benchmarks))
        return 0
    if argv[0] in ("-h", "--help"):
        print(_listing(benchmarks))
        raise SystemExit(0)  # as argparse's --help does
    name, rest = argv[0], argv[1:]
    info = benchmarks.get(name)
    if info is None:
        raise CLIError(f"unknown benchmark {name!r}; installed: {', '.join(benchmarks) or 'none'}")
    parser = argparse.ArgumentParser(prog=f"hilrt bench {name}", description=info.spec.description)
    try:
        info.spec.add_arguments(parser)
    except Exception as exc:  # a broken benchmark must not look like a bug in the CLI
        raise CLIError(
            f"cannot load benchmark {name!r} ({info.plugin}): {type(exc).__name__}: {exc}", 3
        ) from exc
    return int(info.spec.main(parser.parse_args(rest)) or 0)
