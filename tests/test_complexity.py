"""No function of ``hystctl`` over a cyclomatic complexity of :data:`THRESHOLD`, by radon.

radon counts what ruff's C901 (mccabe) leaves out: each boolean operator, each
conditional expression and each comprehension, so a one-line ``a if x and y else b``
weighs as the ``if`` statement it replaces.  ruff's C901 stays at 15 beside this check.

Two kinds of function are let through, each named here with its reason:

* numba-compiled kernels (``@njit`` / ``@jit``), by rule: a kernel is one compiled loop
  over explicit state, updated in place; split into helpers, that state would pass
  through every call of the hot loop.  Each is checked against a plain reference in
  the tests (``tests/test_inverse.py``, ``tests/test_closed_loop.py``).
* :data:`EXCEPTIONS`, a short list with a reason each; a listed function that is gone
  or has come down to the threshold fails the test until it is taken off the list, so
  the list only shrinks.

The threshold is issue 28's 15; the exceptions came off the list as their functions were
split into named stages, and the list is now empty.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest
from radon.complexity import cc_visit
from radon.visitors import Class, Function

PKG = Path(__file__).resolve().parents[1] / "hystctl"

#: Largest radon cyclomatic complexity a function of hystctl may have [-] (issue 28).
THRESHOLD = 15

#: Decorators that compile a function (numba); such a kernel is exempt (module doc).
COMPILERS = {"njit", "jit"}

#: ``path::qualified name`` -> why it is over :data:`THRESHOLD` for now.  Empty: the last
#: ones (diagnosis/, control/repetitive.py, simulation/) are split into named stages.
EXCEPTIONS: dict[str, str] = {}


def _blocks(blocks: list, prefix: str = "") -> list[tuple[str, int, int]]:
    """(qualified name, line, complexity) of every function, method and closure."""
    out = []
    for b in blocks:
        if isinstance(b, Class):
            out += _blocks([*b.methods, *b.inner_classes], f"{prefix}{b.name}.")
        elif isinstance(b, Function):
            name = f"{prefix}{b.classname}.{b.name}" if b.is_method and not prefix else (
                f"{prefix}{b.name}")
            out.append((name, b.lineno, b.complexity))
            out += _blocks(b.closures, f"{name}.")
    return out


def _compiled(source: str) -> set[int]:
    """The ``def`` lines of the functions a numba decorator compiles."""
    lines = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            for dec in node.decorator_list:
                target = dec.func if isinstance(dec, ast.Call) else dec
                name = target.attr if isinstance(target, ast.Attribute) else getattr(
                    target, "id", "")
                if name in COMPILERS:
                    lines.add(node.lineno)
    return lines


def complexities(source: str) -> list[tuple[str, int]]:
    """(qualified name, radon complexity) of each function of ``source`` that is not a
    compiled kernel."""
    compiled = _compiled(source)
    return [(name, cc) for name, line, cc in _blocks(cc_visit(source)) if line not in compiled]


def _measured() -> dict[str, int]:
    found = {}
    for path in sorted(PKG.rglob("*.py")):
        rel = path.relative_to(PKG).as_posix()
        for name, cc in complexities(path.read_text()):
            found[f"{rel}::{name}"] = cc
    return found


MEASURED = _measured()


def test_no_function_over_the_threshold() -> None:
    over = {k: cc for k, cc in MEASURED.items() if cc > THRESHOLD and k not in EXCEPTIONS}
    assert over == {}, (f"radon complexity over {THRESHOLD}: split these into named stages "
                        f"(each returning a value a test can check): {over}")


@pytest.mark.parametrize("name", sorted(EXCEPTIONS))
def test_each_exception_is_still_needed(name: str) -> None:
    assert name in MEASURED, f"{name} no longer exists: take it off EXCEPTIONS"
    assert MEASURED[name] > THRESHOLD, (f"{name} is at {MEASURED[name]}, within the "
                                        f"threshold {THRESHOLD}: take it off EXCEPTIONS")


def test_the_check_counts_boolean_operators_and_exempts_kernels() -> None:
    terms = " or ".join(f"x == {k}" for k in range(THRESHOLD))
    src = (f"def f(x):\n    return 1 if {terms} else 0\n\n"
           f"@njit(cache=True)\ndef g(x):\n    return 1 if {terms} else 0\n\n"
           "class C:\n    def m(self):\n        def inner():\n            return 0\n"
           "        return inner\n")
    found = dict(complexities(src))
    assert found["f"] > THRESHOLD  # one line, no if statement: ruff's C901 gives it 1
    assert "g" not in found
    assert set(found) == {"f", "C.m", "C.m.inner"}
