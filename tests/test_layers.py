"""The layout's rules hold: imports go down the layers of ragno.layers, services never import
each other, every package is installed under ragno.* (no top-level `services`)."""

from __future__ import annotations

import ast
import re
import tomllib
from pathlib import Path

import pytest

from ragno.layers import LAYERS, layer_of, package_of

REPO = Path(__file__).resolve().parent.parent


def _modules() -> dict[str, Path]:
    """Every module of the product, by its installed dotted name."""
    out = {}
    for root, prefix in ((REPO / "ragno", "ragno"), (REPO / "services", "ragno.services")):
        for path in root.rglob("*.py"):
            if "_pb2" in path.name:
                continue
            parts = list(path.relative_to(root).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts.pop()
            out[".".join([prefix, *parts])] = path
    return out


MODULES = _modules()


def _imports(module: str, path: Path) -> list[tuple[int, str]]:
    """(line, imported ragno module) for every import in the file, lazy ones included."""
    tree = ast.parse(path.read_text(), str(path))
    is_pkg = path.name == "__init__.py"
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parent = module.split(".")
                parent = parent[: len(parent) - node.level + (1 if is_pkg else 0)]
                base = ".".join([*parent, *([base] if base else [])])
            for a in node.names:
                sub = f"{base}.{a.name}"
                out.append((node.lineno, sub if sub in MODULES else base))
    return [(n, m) for n, m in out if m == "ragno" or m.startswith("ragno.")]


def _service(module: str) -> str | None:
    m = re.match(r"ragno\.services\.(\w+)", module)
    return m.group(1) if m else None


def test_every_module_has_a_layer():
    assert [m for m in MODULES if package_of(m) is None] == []


def test_imports_go_down_the_layers():
    bad = []
    for module, path in MODULES.items():
        src = package_of(module)
        for line, target in _imports(module, path):
            dst = package_of(target)
            where = f"{path.relative_to(REPO)}:{line}: {module} imports {target}"
            if dst is None:
                bad.append(f"{where} (no such module in the layer table)")
            elif dst != src and layer_of(dst) >= layer_of(src):
                kind = "sideways" if layer_of(dst) == layer_of(src) else "upward"
                bad.append(f"{where} ({kind}: {dst} is in layer {LAYERS[layer_of(dst)][0]!r})")
    assert bad == [], "\n".join(bad)


def test_services_never_import_each_other():
    bad = []
    for module, path in MODULES.items():
        mine = _service(module)
        for line, target in _imports(module, path):
            theirs = _service(target)
            if theirs and theirs != mine:
                bad.append(f"{path.relative_to(REPO)}:{line}: {module} imports {target}")
    assert bad == [], "\n".join(bad)


def test_installed_packages_are_the_folders():
    """pyproject's package list is every package folder, services under ragno.services."""
    conf = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["setuptools"]
    listed = set(conf["packages"])
    assert conf["package-dir"] == {"ragno.services": "services"}
    assert all(p == "ragno" or p.startswith("ragno.") for p in listed)
    folders = {m for m, p in MODULES.items() if p.name == "__init__.py"}
    assert listed == folders


@pytest.mark.parametrize("name", ["services", "tools", "kinsim", "scripted"])
def test_no_generic_top_level_package_is_importable(name):
    """Installed, the project adds `ragno` to the import path and nothing else."""
    import importlib.util
    import subprocess
    import sys

    code = f"import importlib.util, sys; sys.exit(importlib.util.find_spec({name!r}) is not None)"
    # From a neutral directory: the checkout itself is not on the path there.
    rc = subprocess.run([sys.executable, "-c", code], cwd="/").returncode
    assert importlib.util.find_spec("ragno") is not None
    assert rc == 0, f"`import {name}` works outside the checkout"


def test_layer_table_in_the_docs_matches():
    """docs/overview.md shows ragno.layers.LAYERS, row by row."""
    doc = (REPO / "docs" / "overview.md").read_text()
    rows = re.findall(r"^\| (\d) \| (\w+) \| ([^|]+) \|", doc, re.M)
    want = [
        (str(i), name, ", ".join(f"`{p}`" for p in pkgs))
        for i, (name, pkgs, _) in enumerate(LAYERS)
    ]
    assert [(i, n, p.strip()) for i, n, p in rows] == want
