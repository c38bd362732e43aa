"""``hilrt version``: versions of hilrt and of the libraries it runs on."""

from __future__ import annotations

import argparse
import importlib.metadata as md
import platform

from hilrt import __version__

_LIBS = (
    "numpy",
    "pydantic",
    "pluggy",
    "eclipse-zenoh",
    "cma",
    "pybullet",
    "opencv-python-headless",
    "pyserial-asyncio",
)


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("version", help="print hilrt's version and those of its libraries")
    p.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    print(f"hilrt {__version__} (Python {platform.python_version()}, {platform.machine()})")
    for lib in _LIBS:
        try:
            v = md.version(lib)
        except md.PackageNotFoundError:
            v = "not installed"
        print(f"  {lib:24s} {v}")
    return 0
