"""The layering of docs/architecture.md: each layer imports only the layers below it; the core never imports a
plugin package by name; nothing outside hilrt.bus (and the benchmarks' baselines) imports zenoh."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent / "hilrt"

LAYER = {
    "hilrt.types": 1,
    "hilrt.config": 1,
    "hilrt.plugins": 1,
    "hilrt.silence": 1,
    "hilrt.dropped": 1,
    "hilrt.sources": 1,
    "hilrt.motion": 2,
    "hilrt.runtime": 3,
    "hilrt.bus": 4,
    "hilrt.learn": 5,
    "hilrt.testing": 6,
    "hilrt.viz": 6,
    "hilrt.bench": 6,
    "hilrt.cli": 6,
}
PLUGINS = ("hilrt_cmaes", "hilrt_groups", "hilrt_pybullet", "hilrt_dynamixel", "hilrt_vision")


def _layer(module: str) -> int | None:
    for prefix, n in LAYER.items():
        if module == prefix or module.startswith(prefix + "."):
            return n
    return None


def _imports(path: Path) -> list[str]:
    tree = ast.parse(path.read_text())
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.append(node.module)
    return out


def _modules() -> list[tuple[str, Path]]:
    mods = []
    for path in ROOT.rglob("*.py"):
        rel = path.relative_to(ROOT.parent).with_suffix("")
        parts = list(rel.parts)
        if parts[-1] == "__init__":
            parts.pop()
        mods.append((".".join(parts), path))
    return mods


def test_layers_import_only_downward() -> None:
    bad = []
    for mod, path in _modules():
        own = _layer(mod)
        if own is None:
            continue
        for imp in _imports(path):
            other = _layer(imp)
            if other is not None and other > own:
                bad.append(f"{mod} (layer {own}) imports {imp} (layer {other})")
    assert not bad, "\n".join(bad)


def test_core_never_imports_a_plugin_by_name() -> None:
    bad = [
        f"{mod} imports {imp}"
        for mod, path in _modules()
        for imp in _imports(path)
        if imp.split(".")[0] in PLUGINS
    ]
    assert not bad, "\n".join(bad)


def test_only_the_bus_imports_zenoh() -> None:
    bad = [
        mod
        for mod, path in _modules()
        # Benchmarks measure raw Zenoh as their baseline, so they may import it.
        if not mod.startswith(("hilrt.bus", "hilrt.bench"))
        and any(i.split(".")[0] == "zenoh" for i in _imports(path))
    ]
    assert not bad, bad
