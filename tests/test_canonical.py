"""The canonical sign and order rules (hystctl.canonical) and the fit's use of them."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hystctl.canonical import SIGN_FRACTION, canonical_columns, canonical_sign, stable_order
from hystctl.fitting import FitParameter, identifiability


@pytest.mark.parametrize("v", [
    np.array([1.0, 1.0, -1.0]) / np.sqrt(3),   # every component tied in magnitude
    np.array([-1.0, 1.0]) / np.sqrt(2),
    np.array([0.0, -0.5, 0.5, 0.5]),
])
def test_tied_components_get_one_sign_whatever_lapack_returned(v: np.ndarray) -> None:
    # Either sign in, the same vector out: the first significant component is positive.
    a, b = canonical_sign(v), canonical_sign(-v)
    np.testing.assert_array_equal(a, b)
    first = np.flatnonzero(np.abs(a) >= SIGN_FRACTION * np.max(np.abs(a)))[0]
    assert a[first] > 0


def test_round_off_in_a_tie_does_not_flip_the_sign() -> None:
    # The old rule took the sign of the largest component: a 1e-15 nudge of a tie
    # moved which one that is.  The first-significant rule does not care.
    v = np.array([1.0, 1.0, -1.0]) / np.sqrt(3)
    for k in range(3):
        w = v.copy()
        w[k] *= 1 + 1e-15
        np.testing.assert_allclose(canonical_sign(w), v, rtol=1e-14)
        np.testing.assert_allclose(canonical_sign(-w), v, rtol=1e-14)


@settings(max_examples=200, derandomize=True, deadline=None)
@given(st.lists(st.floats(-1e3, 1e3, allow_nan=False), min_size=1, max_size=8))
def test_canonical_sign_is_idempotent_and_sign_blind(values: list[float]) -> None:
    v = np.array(values)
    a = canonical_sign(v)
    np.testing.assert_array_equal(canonical_sign(a), a)
    np.testing.assert_array_equal(canonical_sign(-v), a)


def test_canonical_columns_and_stable_order() -> None:
    m = np.array([[-1.0, 2.0], [1.0, -2.0]])
    np.testing.assert_array_equal(canonical_columns(m), [[1.0, 2.0], [-1.0, -2.0]])
    np.testing.assert_array_equal(stable_order(np.array([2.0, 1.0, 2.0, 1.0])), [1, 3, 0, 2])


def test_identifiability_reports_a_tied_null_direction_with_the_documented_sign() -> None:
    # A rank-2 Jacobian whose null direction is exactly (1, 1, -1)/sqrt(3); both signs
    # of the input basis must give the same loadings (C first, so C positive).
    rng = np.random.default_rng(0)
    basis = np.linalg.qr(np.column_stack([[1, 1, -1], rng.normal(size=(3, 2))]))[0]
    rows = rng.normal(size=(40, 2)) @ basis[:, 1:].T
    pars = [FitParameter("C", 1.0, 0.1, 10.0), FitParameter("eta", 1.0, 0.1, 10.0),
            FitParameter("M_R", 1.0, 0.1, 10.0)]
    for sign in (1.0, -1.0):
        (null,) = identifiability(sign * rows, pars).null_directions
        np.testing.assert_allclose([null.loadings[n] for n in ("C", "eta", "M_R")],
                                   np.array([1, 1, -1]) / np.sqrt(3), atol=1e-9)


def test_realizations_do_not_depend_on_the_input_basis() -> None:
    # The minimal and balanced realizations of one transfer function, given in two
    # orthogonally related bases, must come out as the same matrices: every arbitrary
    # sign, phase and order inside them is fixed by the canonical rules.  Tolerances:
    # round-off of the eigen / Lyapunov solves on a 6-state system with condition ~1e2
    # (measured 3e-14 minimal, 8e-8 on balanced A, whose Gramian square roots amplify it).
    from hystctl.control.statespace import (
        balanced_realization,
        minimal_realization,
        ss,
    )

    rng = np.random.default_rng(3)
    n = 6
    A = rng.normal(size=(n, n)) - 4 * np.eye(n)
    B, C = rng.normal(size=(n, 1)), rng.normal(size=(1, n))
    Q = np.linalg.qr(rng.normal(size=(n, n)))[0]
    one = ss(A, B, C, np.zeros((1, 1)))
    two = ss(Q.T @ A @ Q, Q.T @ B, C @ Q, np.zeros((1, 1)))
    m1, m2 = minimal_realization(one), minimal_realization(two)
    for x, y in ((m1.A, m2.A), (m1.B, m2.B), (m1.C, m2.C)):
        np.testing.assert_allclose(x, y, atol=1e-12)
    (b1, _), (b2, _) = balanced_realization(one), balanced_realization(two)
    for x, y in ((b1.A, b2.A), (b1.B, b2.B), (b1.C, b2.C)):
        np.testing.assert_allclose(x, y, atol=1e-6)
