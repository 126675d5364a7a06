"""Fitted parameters, the SVD identifiability of a Jacobian and the parameter intervals.

:class:`FitParameter` (bounds and fitted coordinate z), :func:`identifiability`
(:class:`Identifiability`, :class:`NullDirection`) and each parameter's 95 %
half-width from the covariance.  Split out of :mod:`hystctl.fitting.least_squares`,
which re-exports every name.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from hystctl.canonical import canonical_sign
from hystctl.errors import ConfigError
from hystctl.fitting.intervals import positive_interval_reason

DEFAULT_RCOND = 1e-3
"""Relative singular value below which a direction is called not identifiable [1]."""

LOADING_THRESHOLD = 0.1
"""|component| of a null direction above which a parameter is said to load on it [1]."""


@dataclass(frozen=True)
class FitParameter:
    """One fitted parameter.

    Attributes
    ----------
    name : str
        Name passed to the model factory [-].
    initial : float
        Starting value [unit of the parameter].
    lower, upper : float
        Bounds, ``lower < initial < upper`` [unit of the parameter].
    log : bool
        Fit ln(p) (requires ``lower > 0``): for positive scale parameters [-].
    """

    name: str
    initial: float
    lower: float
    upper: float
    log: bool = True

    def __post_init__(self) -> None:
        for attr in ("initial", "lower", "upper"):
            if not math.isfinite(getattr(self, attr)):
                raise ConfigError(f"FitParameter {self.name!r}: {attr} must be finite")
        if not self.lower < self.upper:
            raise ConfigError(
                f"FitParameter {self.name!r}: lower = {self.lower!r} must be below "
                f"upper = {self.upper!r}"
            )
        if not self.lower <= self.initial <= self.upper:
            raise ConfigError(
                f"FitParameter {self.name!r}: initial = {self.initial!r} is outside "
                f"[{self.lower!r}, {self.upper!r}]; widen the bounds or move the initial value"
            )
        if self.log and self.lower <= 0:
            raise ConfigError(
                f"FitParameter {self.name!r}: a log parameter needs lower > 0, got "
                f"{self.lower!r}; use log=False or a positive bound"
            )

    # -- coordinates ---------------------------------------------------------------
    @property
    def _scale(self) -> float:
        return abs(self.initial) if self.initial != 0 else (self.upper - self.lower)

    def to_z(self, value: float) -> float:
        """Fitted coordinate of a parameter value [1]."""
        return math.log(value) if self.log else value / self._scale

    def from_z(self, z: float) -> float:
        """Parameter value of a fitted coordinate [unit of the parameter]."""
        return math.exp(z) if self.log else z * self._scale

    def dvalue_dz(self, value: float) -> float:
        """dp/dz at ``value`` (delta method) [unit of the parameter]."""
        return value if self.log else self._scale


@dataclass(frozen=True)
class NullDirection:
    """A direction of parameter space the data do not determine.

    Attributes
    ----------
    relative_singular_value : float
        Its singular value over the largest one [1].
    loadings : dict
        Parameter name -> component of the unit right singular vector [1].
    combination : str
        ``prod p_i^{v_i}`` normalized to the largest exponent 1, e.g.
        ``"C^1 * eta^1 * M_R^-1"``: moving along it leaves the fit unchanged [-].
    """

    relative_singular_value: float
    loadings: dict[str, float]
    combination: str


@dataclass(frozen=True)
class Identifiability:
    """SVD of the scaled Jacobian and what it says.

    Attributes
    ----------
    singular_values : ndarray
        Singular values of J in the fitted coordinates, decreasing [1].
    relative_singular_values : ndarray
        Singular values over the largest [1].
    rcond : float
        Threshold on the relative singular value [1].
    null_directions : list of NullDirection
        Directions below ``rcond``.
    notes : list of str
        Human-readable findings (one sentence each) [-].
    """

    singular_values: np.ndarray
    relative_singular_values: np.ndarray
    rcond: float
    null_directions: list[NullDirection]
    notes: list[str]


def _combination(names: Sequence[str], v: np.ndarray, log: Sequence[bool]) -> str:
    big = float(np.max(np.abs(v)))
    terms = []
    for name, vi, lg in zip(names, v, log, strict=True):
        if abs(vi) <= LOADING_THRESHOLD * big:
            continue
        e = vi / big
        terms.append(f"{name}^{e:.2g}" if lg else f"{e:+.2g}*{name}")
    return " * ".join(terms)


def identifiability(
    jacobian: np.ndarray, parameters: Sequence[FitParameter], rcond: float = DEFAULT_RCOND
) -> Identifiability:
    """SVD of a Jacobian in fitted coordinates, and its non-identifiable directions."""
    names = [p.name for p in parameters]
    _, s, vt = np.linalg.svd(jacobian, full_matrices=False)
    rel = s / s[0] if s.size and s[0] > 0 else np.zeros_like(s)
    nulls = []
    notes = []
    for k in np.flatnonzero(rel < rcond):
        v = vt[k]
        v = canonical_sign(v)  # sign rule of hystctl.canonical: no round-off ties
        combo = _combination(names, v, [p.log for p in parameters])
        nulls.append(NullDirection(float(rel[k]), dict(zip(names, map(float, v), strict=True)),
                                   combo))
        notes.append(
            f"not identifiable: the data do not determine {combo} (relative singular value "
            f"{rel[k]:.1e} < {rcond:g}); fix one of its parameters or fit a combination"
        )
    return Identifiability(s, rel, rcond, nulls, notes)


def _parameter_confidence(parameters: Sequence[FitParameter], values: dict[str, float],
                          ident: Identifiability, cov: np.ndarray, tq: float
                          ) -> tuple[dict[str, float | None], dict[str, str]]:
    """Each parameter's 95 % half-width, or None with the reason (null direction, or an
    interval of a positive parameter that reaches zero); the latter noted in ``ident``."""
    confidence: dict[str, float | None] = {}
    reasons: dict[str, str] = {}
    for k, p in enumerate(parameters):
        null = [d for d in ident.null_directions if abs(d.loadings[p.name]) > LOADING_THRESHOLD]
        if null:
            confidence[p.name] = None
            reasons[p.name] = f"not identifiable: it enters the undetermined combination " \
                              f"{null[0].combination}"
            continue
        half = tq * math.sqrt(max(cov[k, k], 0.0)) * p.dvalue_dz(values[p.name])
        why = positive_interval_reason(values[p.name], half) if p.log else None
        if why is not None:
            confidence[p.name] = None
            reasons[p.name] = why
            ident.notes.append(f"{p.name}: {why}")
        else:
            confidence[p.name] = half
    return confidence, reasons
