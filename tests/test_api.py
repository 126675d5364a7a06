"""The public API: ``hystctl.__all__``, imported on first use, each name documented with
an example that runs (the examples themselves run in ``tests/test_doctests.py``)."""

from __future__ import annotations

import ast
import doctest
import inspect
import json
import subprocess
import sys
from pathlib import Path

import pytest

import hystctl

INIT = Path(hystctl.__file__).resolve()

#: What ``import hystctl`` and ``hystctl.__all__`` must not load (tests/test_cli_convention.py).
HEAVY = ("numpy", "scipy", "control", "h5py", "matplotlib", "numba", "yaml", "typer")

#: Public names without an Examples section of their own, and why.
NO_EXAMPLE = {
    "TERFENOL_D": "a constant (a named HEMParameters set, whose docstring has the example)",
    "DiagnosisSettings": "defined in hystctl/diagnosis/, owned by the diagnosis; "
                         "run_diagnose's example builds one",
}


def test_import_lists_the_api_and_loads_no_numerics() -> None:
    code = ("import json, sys, hystctl\n"
            "names = list(hystctl.__all__)\n"
            f"print(json.dumps([names, [m for m in {HEAVY!r} if m in sys.modules]]))\n")
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    names, loaded = json.loads(run.stdout)
    assert loaded == []
    assert names == hystctl.__all__ and len(set(names)) == len(names)
    for name in ("HomogenizedEnergyModel", "Algorithm1Inverse", "ExactInverse", "run_fit",
                 "run_synth", "run_checked_simulation", "run_diagnose", "load_config",
                 "read_simulation", "read_controller"):
        assert name in names


def test_the_package_imports_nothing_at_its_top() -> None:
    """Only the standard library's importlib: the API's modules are named by strings, so
    the package ties no module to itself (tests/test_layers.py's cycle check) and loads
    none of them until asked."""
    imports = [node for node in ast.parse(INIT.read_text()).body
               if isinstance(node, (ast.Import, ast.ImportFrom))]
    assert [ast.unparse(node) for node in imports] == ["import importlib as _importlib"]


def test_every_name_resolves_and_is_listed_by_dir() -> None:
    for name in hystctl.__all__:
        assert getattr(hystctl, name) is not None
    assert set(hystctl.__all__) <= set(dir(hystctl))
    assert hystctl.read_simulation.__module__ == "hystctl.results.simulate"


def test_an_unknown_name_says_where_the_api_is() -> None:
    with pytest.raises(AttributeError, match=r"no attribute 'run_everything'.*__all__"):
        hystctl.run_everything  # noqa: B018


@pytest.mark.parametrize("name", [n for n in hystctl.__all__ if n not in NO_EXAMPLE])
def test_every_public_name_has_an_example(name: str) -> None:
    obj = getattr(hystctl, name)
    doc = inspect.getdoc(obj) or ""
    assert "Examples\n--------" in doc, f"{name}: no numpydoc Examples section"
    examples = doctest.DocTestParser().get_examples(doc)
    assert examples, f"{name}: its Examples section has no >>> example"
    assert any("from hystctl import" in e.source for e in examples), \
        f"{name}: the example does not use the public API"
