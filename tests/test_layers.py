"""The house's layer contract (DESIGN.md): dependencies point one way, and no package reaches into another's privates.

controllers <- interfaces <- offboard, sim_bridge <- tools: a package may import only the packages listed for it in
``ALLOWED``. Across packages only public names travel: ``from offboard.loop import _tick`` or ``link_transport._sock``
(a module of another package, then a private attribute) is a leak of an implementation detail that a refactor of
the other room would silently break. (``controllers/`` is checked for purity on its own:
tests/controllers/test_controllers_purity.py.)
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
ALLOWED = {
    "controllers": set(),
    "interfaces": {"controllers"},
    "offboard": {"controllers", "interfaces"},
    "sim_bridge": {"controllers", "interfaces"},
    "tools": {"controllers", "interfaces", "offboard", "sim_bridge"},
}


def _is_private(name: str) -> bool:
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


def violations(source: str, package: str, filename: str = "<src>") -> list[str]:
    """Every breach of the layer contract in ``source``, a module of ``package`` (empty if none)."""
    problems = []
    foreign_modules: set[str] = set()  # local names bound to modules of other packages
    for node in ast.walk(ast.parse(source, filename)):
        if isinstance(node, ast.Import):
            for alias in node.names:
                top = alias.name.split(".")[0]
                if top in ALLOWED and top != package:
                    if top not in ALLOWED[package]:
                        problems.append(f"{filename}:{node.lineno}: {package} imports {alias.name}")
                    foreign_modules.add(alias.asname or top)
                    if any(_is_private(part) for part in alias.name.split(".")[1:]):
                        problems.append(f"{filename}:{node.lineno}: imports private module {alias.name}")
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            top = node.module.split(".")[0]
            if top not in ALLOWED or top == package:
                continue
            if top not in ALLOWED[package]:
                problems.append(f"{filename}:{node.lineno}: {package} imports {node.module}")
            if any(_is_private(part) for part in node.module.split(".")[1:]):
                problems.append(f"{filename}:{node.lineno}: imports private module {node.module}")
            for alias in node.names:
                if _is_private(alias.name):
                    problems.append(f"{filename}:{node.lineno}: imports private {node.module}.{alias.name}")
                else:
                    foreign_modules.add(alias.asname or alias.name)
    for node in ast.walk(ast.parse(source, filename)):
        if (
            isinstance(node, ast.Attribute)
            and _is_private(node.attr)
            and isinstance(node.value, ast.Name)
            and node.value.id in foreign_modules
        ):
            problems.append(f"{filename}:{node.lineno}: reaches into {node.value.id}.{node.attr}")
    return problems


def _modules():
    out = []
    for package in ALLOWED:
        files = sorted((ROOT / package).rglob("*.py"))
        assert files, package
        out += [(package, f) for f in files]
    return out


@pytest.mark.parametrize("package, path", _modules(), ids=lambda v: v if isinstance(v, str) else v.name)
def test_module_keeps_the_layer_contract(package, path):
    assert violations(path.read_text(), package, str(path.relative_to(ROOT))) == []


@pytest.mark.parametrize(
    "package, bad",
    [
        ("controllers", "import interfaces.frames"),
        ("interfaces", "from offboard.loop import OffboardLoop"),
        ("interfaces", "import tools.cli"),
        ("offboard", "from sim_bridge.plant import Plant"),
        ("offboard", "import tools.replay"),
        ("sim_bridge", "from offboard.config import OffboardConfig"),
        ("tools", "from offboard.loop import _tick_once"),
        ("tools", "from offboard._internal import helper"),
        ("tools", "from offboard import mavlink_link\nx = mavlink_link._parse"),
        ("tools", "import offboard.link_transport as lt\nlt._sock"),
        ("sim_bridge", "from interfaces import frames\nframes._cache.clear()"),
    ],
)
def test_checker_flags_each_breach(package, bad):
    assert violations(bad, package) != []


def test_checker_accepts_the_contract():
    good = (
        "from offboard.loop import OffboardLoop\nimport interfaces.frames as fr\nfrom . import _local\n"
        "from tools.replay import _helper\nx = fr.quat_from_euler\nobj._private = 1\nfr.__name__\n"
    )
    assert violations(good, "tools") == []
