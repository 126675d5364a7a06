"""Canonical choices for the arbitrary parts of matrix decompositions.

A singular vector or an eigenvector is defined only up to its sign, and a sort
over equal keys only up to the order of the ties.  LAPACK picks both by
round-off, which differs between CPUs, BLAS kernels and thread counts.  Where
such a choice reaches a user (printed loadings, a stored controller
realization) or a decision, hystctl fixes it by one rule, written here once:

* **sign**: the first component, in the vector's own order, whose magnitude
  is at least :data:`SIGN_FRACTION` of the largest is made positive.  Ties in
  magnitude are common (a null direction such as (1, 1, -1)/sqrt(3)), so the
  rule never asks *which* component is largest; it only asks whether a
  component clears a threshold far above round-off.
* **phase**: a complex singular pair (u, v) is turned by the unit factor that
  makes the same first significant component of v real and positive
  (``hystctl.control.statespace``); for real pairs that is the sign rule.
* **order**: a sort is stable over its keys, and ties are broken by the
  original index (:func:`stable_order`); modes of a realization are ordered by
  real part, then imaginary part.
* **states**: each state of a balanced realization gets the sign that makes its
  row of B (then its column of C) follow the sign rule.
"""

from __future__ import annotations

import numpy as np

SIGN_FRACTION = 0.1
"""A component counts for the sign rule once |v_i| >= this x max |v| [-]."""


def canonical_sign(vector: np.ndarray) -> np.ndarray:
    """``vector`` times +-1 so that its first significant component is positive.

    Parameters
    ----------
    vector : ndarray, shape (n,)
        Any real vector (a singular or eigenvector).  A zero vector is returned as is.
    """
    v = np.asarray(vector, dtype=float)
    big = float(np.max(np.abs(v))) if v.size else 0.0
    if big == 0.0:
        return v.copy()
    first = int(np.flatnonzero(np.abs(v) >= SIGN_FRACTION * big)[0])
    return v if v[first] > 0 else -v


def canonical_columns(matrix: np.ndarray) -> np.ndarray:
    """Each column of ``matrix`` with :func:`canonical_sign` applied (a new array)."""
    m = np.array(matrix, dtype=float, copy=True)
    for k in range(m.shape[1]):
        m[:, k] = canonical_sign(m[:, k])
    return m


def stable_order(keys: np.ndarray) -> np.ndarray:
    """Indices that sort ``keys`` ascending, ties by original index (a stable sort)."""
    return np.argsort(np.asarray(keys), kind="stable")
