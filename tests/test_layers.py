"""The package's layers import downwards only: plant → value function → proxy (SNGP) → policy → experiment.

Every ``import`` / ``from … import`` statement of every module in a layer, at any depth (imports inside
functions count too: they are how a lower layer would call a higher one lazily), is resolved to an
absolute ``casadi_sngp.<subpackage>`` name and checked against the subpackages that layer must not use;
the only lazy arrows allowed are those of ``LAZY_ALLOWED``.
"""

from __future__ import annotations

import ast
import sys
from pathlib import Path

import pytest

import casadi_sngp

PACKAGE = Path(casadi_sngp.__file__).parent

#: layer -> the subpackages (and top-level modules) it must not import
FORBIDDEN = {
    "plants": {"value", "proxy", "sngp", "export", "policy", "experiment", "cli"},
    "value": {"proxy", "sngp", "export", "policy", "experiment", "cli"},
    "proxy": {"policy", "experiment", "cli"},
    "sngp": {"export", "proxy", "policy", "experiment", "cli"},
    "policy": {"experiment", "cli"},
    "export": {"proxy", "policy", "experiment", "cli"},
    # the command line sits on top: what it shares with the layers (load_plant) lives in them
    "experiment": {"cli"},
    "controller": {"cli"},
    "envs": {"cli"},
}

#: layer -> the higher subpackages it may import inside a function only (called after import, never loaded
#: with the layer): SNGPRegressor.sympy()/latex()/casadi()/c() call the exports, as PySR's regressor does
LAZY_ALLOWED = {"sngp": {"export"}}


def lazy_import_lines(path: Path) -> set[int]:
    """Lines of the imports inside a function of the file at ``path``."""
    functions = [f for f in ast.walk(ast.parse(path.read_text())) if isinstance(f, (ast.FunctionDef, ast.AsyncFunctionDef))]
    return {n.lineno for f in functions for n in ast.walk(f) if isinstance(n, (ast.Import, ast.ImportFrom))}


def imported_modules(path: Path) -> list[tuple[int, str]]:
    """(line, absolute module name) of every import in the file at ``path`` inside the package."""
    package = ["casadi_sngp", *path.relative_to(PACKAGE).with_suffix("").parts[:-1]]
    found = []
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Import):
            found += [(node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level == 0:
                base = node.module or ""
            else:
                # `from ..a import b` inside casadi_sngp/x/ is casadi_sngp.a; `from .. import a` is casadi_sngp.a
                stem = package[: len(package) - node.level + 1]
                base = ".".join(stem + ([node.module] if node.module else []))
            if node.module is None:
                found += [(node.lineno, f"{base}.{alias.name}") for alias in node.names]
            else:
                found.append((node.lineno, base))
    return found


def violations(layer: str) -> list[str]:
    bad = []
    for path in sorted((PACKAGE / layer).rglob("*.py")):
        lazy = lazy_import_lines(path)
        for line, module in imported_modules(path):
            parts = module.split(".")
            if parts[0] == "casadi_sngp" and len(parts) > 1 and parts[1] in FORBIDDEN[layer] and not (
                    line in lazy and parts[1] in LAZY_ALLOWED.get(layer, ())):
                bad.append(f"{path.relative_to(PACKAGE)}:{line} imports {module}")
    return bad


def test_the_resolver_sees_relative_absolute_and_nested_imports(tmp_path, monkeypatch):
    layer = tmp_path / "value"
    layer.mkdir()
    (layer / "m.py").write_text(
        "from ..plants.plant import Plant\n"
        "from . import basis\n"
        "from .. import policy\n"
        "import casadi_sngp.proxy.training\n"
        "def f():\n"
        "    from ..experiment import simulate\n"
    )
    monkeypatch.setattr(sys.modules[__name__], "PACKAGE", tmp_path)
    assert [m for _, m in imported_modules(layer / "m.py")] == [
        "casadi_sngp.plants.plant",
        "casadi_sngp.value.basis",
        "casadi_sngp.policy",
        "casadi_sngp.proxy.training",
        "casadi_sngp.experiment",
    ]
    assert violations("value") == [
        "value/m.py:3 imports casadi_sngp.policy",
        "value/m.py:4 imports casadi_sngp.proxy.training",
        "value/m.py:6 imports casadi_sngp.experiment",
    ]


@pytest.mark.parametrize("layer", ["plants", "value", "proxy", "policy", "experiment", "controller", "envs"])
def test_layer_imports_only_lower_layers(layer):
    assert violations(layer) == []


def test_sngp_imports_no_export_proxy_policy_or_experiment():
    assert violations("sngp") == []


def test_export_imports_no_proxy_policy_or_experiment():
    assert violations("export") == []


#: inside experiment/: the results types and the report are below the pipeline that fills them
EXPERIMENT_FORBIDDEN = {
    "results": {"casadi_sngp.experiment.reproduce", "casadi_sngp.experiment.report", "casadi_sngp.experiment.config"},
    "report": {"casadi_sngp.experiment.reproduce", "casadi_sngp.experiment.simulate", "casadi_sngp.policy"},
    "config": {"casadi_sngp.experiment.reproduce", "casadi_sngp.experiment.report"},
    "checkpoint": {"casadi_sngp.experiment.reproduce", "casadi_sngp.experiment.report"},
}


@pytest.mark.parametrize("module", sorted(EXPERIMENT_FORBIDDEN))
def test_no_import_circle_inside_the_experiment(module):
    path = PACKAGE / "experiment" / f"{module}.py"
    bad = [f"{module}.py:{line} imports {name}" for line, name in imported_modules(path)
           if any(name == f or name.startswith(f + ".") for f in EXPERIMENT_FORBIDDEN[module])]
    assert bad == []
