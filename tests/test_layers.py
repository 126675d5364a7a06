"""The layering rules, checked on the import statements of every module.

* Pure numerics (models, inverse, fitting, transducer, control, simulation,
  diagnosis, canonical, runtime, names) never import edge libraries, the run engine or
  edge modules.  ``runtime`` holds the run contract they share with the engine: the one
  ``Runner`` type, the one failure policy and the in-process runner; ``names`` the
  names every layer shares (kinds, structures, cases, designs, generators) and their
  checks.
* Orchestration (experiments) may import numerics but no edge library, no edge module
  and not the run engine: its studies and the diagnosis sweep hand their jobs to a
  ``Runner``, and the CLI hands in the engine.
* The run engine (``hystctl.runs``) sits above orchestration: it may import numerics,
  experiments and the file edges of io (config, data, files), never figures or cli.
* The file edges (io) read and write files for every layer and import no layer above
  numerics: not experiments (whose result types the result files of ``hystctl.results``
  read and write), not the run engine, not figures or cli.
* The other edges (results, figures, cli) may import anything.
* No module imports an underscore name (a private module, package or object)
  from another package; "package" is the directory, so
  ``hystctl/models/hem.py`` could import a ``hystctl.models._kernels`` and
  ``hystctl/inverse.py`` could not.
* No command module of ``cli/`` imports another; they share only the app
  object and its helpers (``cli/app.py``).
* No import cycle among the modules of ``hystctl``.
* No module reads an underscore attribute of another object (``x._y`` with
  ``x`` other than ``self`` / ``cls``).

Relative imports (``from .x import y``) are resolved to absolute names first,
and ``from p import n`` counts as an import of ``p.n``, so both spellings of the
same import are checked alike.
"""

from __future__ import annotations

import ast
from collections.abc import Iterator
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[1] / "hystctl"
EDGE_LIBRARIES = {"typer", "h5py", "yaml", "matplotlib", "rich", "click"}
EDGE_MODULES = {"hystctl.io", "hystctl.figures", "hystctl.cli", "hystctl.experiments",
                "hystctl.runs", "hystctl.results"}
NUMERIC = ["models", "canonical.py", "runtime.py", "names.py", "inverse.py", "fitting",
           "transducer.py", "control", "simulation", "diagnosis"]
#: Modules of cli/ that are not commands: the package, the shared app object, the registry.
CLI_SHARED = {"hystctl.cli", "hystctl.cli.app", "hystctl.cli.commands"}



def _module_name(path: Path) -> str:
    parts = path.relative_to(PKG.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _package_name(path: Path) -> str:
    """The package a file lives in: its directory, dotted."""
    return ".".join(path.parent.relative_to(PKG.parent).parts)


ALL_FILES = sorted(PKG.rglob("*.py"))
MODULES = {_module_name(p): p for p in ALL_FILES}


def _modules(entry: str) -> list[Path]:
    path = PKG / entry
    if path.is_dir():
        return sorted(path.rglob("*.py"))
    return [path] if path.exists() else []


def _imported(source: str, package: str) -> Iterator[tuple[str, int]]:
    """Absolute dotted name and line of everything imported, at any depth of the file.

    ``package`` is the importing file's package, against which relative
    imports are resolved; ``from p import n`` yields ``p.n``.
    """
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield alias.name, node.lineno
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = package.split(".")
                anchor = ".".join(parts[: len(parts) - node.level + 1])
                base = f"{anchor}.{base}" if base else anchor
            for alias in node.names:
                yield (base if alias.name == "*" else f"{base}.{alias.name}"), node.lineno


def _imports(path: Path) -> list[tuple[str, int]]:
    return list(_imported(path.read_text(), _package_name(path)))


def _violations(names: list[tuple[str, int]], forbidden_modules: set[str]) -> list[str]:
    bad = []
    for name, _ in names:
        if name.split(".")[0] in EDGE_LIBRARIES:
            bad.append(name)
        if any(name == m or name.startswith(m + ".") for m in forbidden_modules):
            bad.append(name)
    return bad


def _ids(p: Path) -> str:
    return str(p.relative_to(PKG))


@pytest.mark.parametrize("path", [p for e in NUMERIC for p in _modules(e)], ids=_ids)
def test_numerics_import_no_edges(path: Path) -> None:
    assert _violations(_imports(path), EDGE_MODULES) == []


@pytest.mark.parametrize("path", _modules("experiments"), ids=_ids)
def test_orchestration_imports_no_edge_libraries(path: Path) -> None:
    assert _violations(_imports(path), {"hystctl.io", "hystctl.figures", "hystctl.cli",
                                        "hystctl.runs", "hystctl.results"}) == []


def _forbidden(names: list[tuple[str, int]], modules: set[str]) -> list[str]:
    return [name for name, _ in names
            if any(name == m or name.startswith(m + ".") for m in modules)]


@pytest.mark.parametrize("path", _modules("runs"), ids=_ids)
def test_run_engine_imports_no_figures_or_cli(path: Path) -> None:
    assert _forbidden(_imports(path), {"hystctl.figures", "hystctl.cli",
                                       "hystctl.results"}) == []


@pytest.mark.parametrize("path", _modules("io"), ids=_ids)
def test_file_edges_import_no_layer_above_numerics(path: Path) -> None:
    assert _forbidden(_imports(path), {"hystctl.experiments", "hystctl.runs",
                                       "hystctl.results", "hystctl.figures",
                                       "hystctl.cli"}) == []


# -- private names -----------------------------------------------------------------------
def _private_owner(name: str) -> str | None:
    """The package that owns the first underscore component of ``name`` (None if public).

    A private object of a module belongs to the module's package; a private
    module or subpackage to the package that contains it.
    """
    parts = name.split(".")
    for i, part in enumerate(parts):
        if part.startswith("_") and not (part.startswith("__") and part.endswith("__")):
            owner = ".".join(parts[:i])
            path = MODULES.get(owner)
            if path is not None and path.name != "__init__.py":
                return _package_name(path)
            return owner
    return None


def _private_imports(names: list[tuple[str, int]], package: str) -> list[str]:
    return [f"{name} (line {line})" for name, line in names
            if (owner := _private_owner(name)) is not None and owner != package]


@pytest.mark.parametrize("path", ALL_FILES, ids=_ids)
def test_no_private_names_from_another_package(path: Path) -> None:
    assert _private_imports(_imports(path), _package_name(path)) == []


# -- cli commands --------------------------------------------------------------------------
def _cli_cross_imports(module: str, names: list[tuple[str, int]]) -> list[str]:
    if module in CLI_SHARED:
        return []
    return [f"{name} (line {line})" for name, line in names
            if (name == "hystctl.cli" or name.startswith("hystctl.cli."))
            and _target(name) not in CLI_SHARED | {module}]


@pytest.mark.parametrize("path", _modules("cli"), ids=_ids)
def test_cli_commands_do_not_import_each_other(path: Path) -> None:
    assert _cli_cross_imports(_module_name(path), _imports(path)) == []


# -- cycles --------------------------------------------------------------------------------
def _target(name: str) -> str | None:
    """The hystctl module an imported name lives in: its longest prefix that is a module."""
    parts = name.split(".")
    for n in range(len(parts), 0, -1):
        if ".".join(parts[:n]) in MODULES:
            return ".".join(parts[:n])
    return None


def _graph() -> dict[str, set[str]]:
    """module -> hystctl modules it imports, counting imports at every depth.

    Function-level imports count too: a lazy import is the usual way a cycle
    is hidden, and it still ties both modules together (neither can be read,
    tested or moved without the other).  An import edge goes to the named
    module only, not to the packages above it.
    """
    graph: dict[str, set[str]] = {}
    for module, path in MODULES.items():
        targets = {_target(name) for name, _ in _imports(path)}
        graph[module] = {t for t in targets if t is not None and t != module}
    return graph


def _cycles(graph: dict[str, set[str]]) -> list[frozenset[str]]:
    """Strongly connected components with more than one module (Tarjan, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[frozenset[str]] = []
    for root in sorted(graph):
        if root in index:
            continue
        work = [(root, iter(sorted(graph[root])))]
        index[root] = low[root] = len(index)
        stack.append(root)
        on_stack.add(root)
        while work:
            node, children = work[-1]
            child = next(children, None)
            if child is not None:
                if child not in index:
                    index[child] = low[child] = len(index)
                    stack.append(child)
                    on_stack.add(child)
                    work.append((child, iter(sorted(graph.get(child, ())))))
                elif child in on_stack:
                    low[node] = min(low[node], index[child])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[node])
            if low[node] == index[node]:
                component = set()
                while True:
                    member = stack.pop()
                    on_stack.discard(member)
                    component.add(member)
                    if member == node:
                        break
                if len(component) > 1:
                    found.append(frozenset(component))
    return found


def test_no_import_cycles() -> None:
    cycles = _cycles(_graph())
    assert [sorted(c) for c in cycles] == []


# -- private attributes --------------------------------------------------------------------
def _private_attribute_reads(source: str) -> list[str]:
    bad = []
    for node in ast.walk(ast.parse(source)):
        if not (isinstance(node, ast.Attribute) and node.attr.startswith("_")):
            continue
        if node.attr.startswith("__") and node.attr.endswith("__"):
            continue
        if isinstance(node.value, ast.Name) and node.value.id in {"self", "cls"}:
            continue
        bad.append(f"{ast.unparse(node)} (line {node.lineno})")
    return bad


@pytest.mark.parametrize("path", ALL_FILES, ids=_ids)
def test_no_private_attribute_reads(path: Path) -> None:
    assert _private_attribute_reads(path.read_text()) == []


# -- the checkers themselves must be able to fail -------------------------------------------
def test_io_check_detects_a_violation() -> None:
    names = list(_imported("from hystctl.experiments.fit import run_fit\n", "hystctl.io"))
    assert _forbidden(names, {"hystctl.experiments"}) == ["hystctl.experiments.fit.run_fit"]


def test_layer_check_detects_a_violation() -> None:
    names = list(_imported("import h5py\nfrom hystctl.cli import app\n", "hystctl.models"))
    assert set(_violations(names, EDGE_MODULES)) == {"h5py", "hystctl.cli.app"}


def test_relative_imports_are_resolved() -> None:
    src = "from . import hem\nfrom ._kernels import advance\nfrom ..io import hdf5\n"
    names = [n for n, _ in _imported(src, "hystctl.models")]
    assert names == ["hystctl.models.hem", "hystctl.models._kernels.advance",
                     "hystctl.io.hdf5"]
    assert _violations(list(_imported(src, "hystctl.models")), EDGE_MODULES) == ["hystctl.io.hdf5"]


def test_private_check_detects_a_violation() -> None:
    src = "from hystctl.models import _kernels\nfrom hystctl.models.hem import _relay_arrays\n"
    assert len(_private_imports(list(_imported(src, "hystctl")), "hystctl")) == 2
    # The same imports from inside the package are fine.
    assert _private_imports(list(_imported(src, "hystctl.models")), "hystctl.models") == []
    assert len(_private_imports([("numpy._core", 1)], "hystctl")) == 1


def test_cli_check_detects_a_violation() -> None:
    src = "from hystctl.cli.simulate import x\nfrom hystctl.cli.app import app\n"
    names = list(_imported(src, "hystctl.cli"))
    assert _cli_cross_imports("hystctl.cli.study", names) == ["hystctl.cli.simulate.x (line 1)"]


def test_cycle_check_detects_a_cycle() -> None:
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}, "e": set()}
    assert _cycles(graph) == [frozenset({"a", "b", "c"})]


def test_private_attribute_check_detects_a_read() -> None:
    src = "def f(m):\n    return m._weights, self._ok, m.__class__\n"
    assert _private_attribute_reads(src) == ["m._weights (line 2)"]
