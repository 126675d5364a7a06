"""The layering rule: pure numerics never import edge libraries or edge modules.

Numerics: models, inverse, fitting, transducer, control, simulation, diagnosis.
Orchestration (experiments) may import numerics but no edge library either.
Edges (io, figures, cli) may import anything.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[1] / "hystctl"
EDGE_LIBRARIES = {"typer", "h5py", "yaml", "matplotlib", "rich", "click"}
EDGE_MODULES = {"hystctl.io", "hystctl.figures", "hystctl.cli", "hystctl.experiments"}
NUMERIC = ["models", "canonical.py", "runtime.py", "inverse.py", "fitting.py", "transducer.py",
           "control", "simulation", "diagnosis"]


def _modules(entry: str) -> list[Path]:
    path = PKG / entry
    if path.is_dir():
        return sorted(path.rglob("*.py"))
    return [path] if path.exists() else []


def _imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(), filename=str(path))
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
    return names


def _violations(path: Path, forbidden_modules: set[str]) -> list[str]:
    bad = []
    for name in _imports(path):
        if name.split(".")[0] in EDGE_LIBRARIES:
            bad.append(name)
        if any(name == m or name.startswith(m + ".") for m in forbidden_modules):
            bad.append(name)
    return bad


@pytest.mark.parametrize(
    "path", [p for e in NUMERIC for p in _modules(e)], ids=lambda p: str(p.relative_to(PKG))
)
def test_numerics_import_no_edges(path: Path) -> None:
    assert _violations(path, EDGE_MODULES) == []


@pytest.mark.parametrize(
    "path", _modules("experiments"), ids=lambda p: str(p.relative_to(PKG))
)
def test_orchestration_imports_no_edge_libraries(path: Path) -> None:
    assert _violations(path, {"hystctl.io", "hystctl.figures", "hystctl.cli"}) == []


def test_layer_check_detects_a_violation(tmp_path: Path) -> None:
    # The checker itself must be able to fail.
    bad = tmp_path / "bad.py"
    bad.write_text("import h5py\nfrom hystctl.cli import app\n")
    assert set(_violations(bad, EDGE_MODULES)) == {"h5py", "hystctl.cli"}
