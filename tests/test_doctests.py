"""The doctests of the public API run in ``make test``.

Every module a name of ``hystctl.__all__`` is defined in, the package itself, and every
other module of ``hystctl`` whose docstrings hold an example (``>>>``), one test per
module (so ``-n 2`` shares them out).  They run as ``python -m doctest`` runs them: no
option flags beyond the ``# doctest:`` directives the examples give, warnings as errors
(pyproject's ``filterwarnings``), in a temporary folder (``tempfile.mkdtemp`` of an
example lands in the test's ``tmp_path``), on one BLAS thread as a command runs
(:func:`hystctl.pinned_threads`; on a loaded machine a second thread makes a synthesis
ten times slower).
"""

from __future__ import annotations

import doctest
import importlib
import inspect
import io
import tempfile
from pathlib import Path

import pytest

import hystctl

PKG = Path(hystctl.__file__).resolve().parent


def _module_name(path: Path) -> str:
    parts = path.relative_to(PKG.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def api_modules() -> list[str]:
    """The modules the public names are defined in (read without importing them)."""
    found = {"hystctl"}
    for name in hystctl.__all__:
        module = inspect.getmodule(getattr(hystctl, name))
        assert module is not None, name
        found.add(module.__name__)
    return sorted(found)


def example_modules() -> list[str]:
    """Every module of hystctl with an example in its source, and the API's modules."""
    with_examples = {_module_name(p) for p in PKG.rglob("*.py") if ">>> " in p.read_text()}
    return sorted(with_examples | set(api_modules()))


@pytest.mark.parametrize("module_name", example_modules())
def test_examples_run(module_name: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
                      ) -> None:
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    module = importlib.import_module(module_name)
    out = io.StringIO()
    runner = doctest.DocTestRunner(verbose=False)
    with hystctl.pinned_threads(1):
        for test in doctest.DocTestFinder().find(module, module_name):
            runner.run(test, out=out.write)
    result = runner.summarize(verbose=False)
    assert result.failed == 0, out.getvalue()
    if ">>> " in Path(module.__file__).read_text():
        assert result.attempted > 0, f"{module_name}: its examples were not found"
