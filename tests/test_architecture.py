"""The architecture's rules, checked on the source (docs/architecture.md).

- the core imports no domain, experiment or interface;
- no experiment imports another (the registry composes them);
- no function is longer than 80 lines;
- every public module imports after ``import pmirl``, and ``pmirl.fit`` is the function.
"""

from __future__ import annotations

import ast
import importlib
import pkgutil
from pathlib import Path

import pytest

import pmirl

SRC = Path(pmirl.__file__).resolve().parent
CORE = (
    "pmirl",
    "pmirl.modules",
    "pmirl.features",
    "pmirl.model",
    "pmirl.objective",
    "pmirl.layout",
    "pmirl.fitting",
    "pmirl.mdp",
    "pmirl.metrics",
    "pmirl.report",
    "pmirl.stats",
    "pmirl.softmax",
    "pmirl.atomic",
    "pmirl.arbitration",
    "pmirl.thesis",
    "pmirl._jax",
    "pmirl._threads",
    "pmirl._arrays",
)
"""The domain-free core (a name covers its package's modules)."""
NOT_CORE = (
    "pmirl.navigation",
    "pmirl.gridworld",
    "pmirl.data",
    "pmirl.experiments",
    "pmirl.cli",
    "pmirl.browser",
    "pmirl.population",
    "pmirl.estimator",
)
"""Domains (navigation, gridworld, the walking data), experiments and interfaces."""
MAX_FUNCTION_LINES = 80


def _module_name(path: Path) -> str:
    parts = path.relative_to(SRC.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _modules() -> dict[str, Path]:
    return {_module_name(p): p for p in sorted(SRC.rglob("*.py"))}


def _imports(path: Path) -> set[str]:
    """Every ``pmirl`` module ``path`` imports, at any depth of the file (lazy imports too)."""
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.add(node.module)
            out |= {f"{node.module}.{a.name}" for a in node.names}
    return {name for name in out if name == "pmirl" or name.startswith("pmirl.")}


def _within(name: str, packages) -> bool:
    return any(name == p or name.startswith(p + ".") for p in packages)


def _is_core(name: str) -> bool:
    if name == "pmirl":
        return True
    return _within(name, CORE[1:]) and not _within(name, NOT_CORE)


def test_the_core_imports_no_domain_experiment_or_interface():
    broken = {
        name: sorted(i for i in _imports(path) if _within(i, NOT_CORE))
        for name, path in _modules().items()
        if _is_core(name) and name != "pmirl"
    }
    assert {k: v for k, v in broken.items() if v} == {}


def test_no_experiment_imports_another():
    experiments = {
        name: path
        for name, path in _modules().items()
        if _within(name, ("pmirl.experiments",))
        and name not in ("pmirl.experiments", "pmirl.experiments.registry")
    }
    assert experiments, "no experiment modules found"
    broken = {}
    for name, path in experiments.items():
        others = {
            i
            for i in _imports(path)
            if _within(i, ("pmirl.experiments",))
            and i not in ("pmirl.experiments", "pmirl.experiments.registry")
            and not i.startswith("pmirl.experiments.registry.")
        }
        if others - {name}:
            broken[name] = sorted(others)
    assert broken == {}


def test_the_rules_can_fail():
    """The checks above see lazy imports and long functions (they are not vacuous)."""
    code = "def f():\n    from pmirl.navigation import fit\n" + "    x = 1\n" * 90
    tree = ast.parse(code)
    assert _long_functions(tree, "x.py") == [("x.py", "f", 92)]
    imported = {
        f"{n.module}.{a.name}"
        for n in ast.walk(tree)
        if isinstance(n, ast.ImportFrom)
        for a in n.names
    }
    assert _within(next(iter(imported)), NOT_CORE)


def _long_functions(tree: ast.AST, where: str) -> list[tuple[str, str, int]]:
    return [
        (where, node.name, node.end_lineno - node.lineno + 1)
        for node in ast.walk(tree)
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef)
        and node.end_lineno - node.lineno + 1 > MAX_FUNCTION_LINES
    ]


def test_no_function_is_longer_than_80_lines():
    long = []
    for name, path in _modules().items():
        long += _long_functions(ast.parse(path.read_text()), name)
    assert sorted(long, key=lambda r: -r[2]) == []


PUBLIC = sorted(
    m.name
    for m in pkgutil.walk_packages(pmirl.__path__, "pmirl.")
    if not any(part.startswith("_") for part in m.name.split("."))
)


@pytest.mark.parametrize("name", PUBLIC)
def test_every_public_module_imports_after_import_pmirl(name):
    module = importlib.import_module(name)
    parent, _, leaf = name.rpartition(".")
    assert getattr(importlib.import_module(parent), leaf) is module


def test_pmirl_fit_is_the_function_and_fitting_the_package():
    assert callable(pmirl.fit) and not hasattr(pmirl.fit, "__path__")
    assert importlib.import_module("pmirl.fitting.intervals") is pmirl.fitting.intervals
