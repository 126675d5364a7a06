"""Inverse of the homogenized energy model: field H needed for a magnetization M (Section 2.2).

Two inverses share one interface (``initial_state``, ``step``, ``invert``):

* :class:`Algorithm1Inverse` -- Algorithm 1 of the paper exactly as published:
  from (H_prev, M_prev), step the field by Delta-H in the direction of the
  requested change dM, evaluating the forward model (14) after every step,
  until the predicted magnetization passes M_new; then interpolate linearly
  between the last two points.  The published line ``H_tmp = H_tmp + Delta H dM``
  is read, as its name says ("a step of Delta-H"), as a field step of size
  Delta-H [A/m] in the direction of dM: ``H_tmp += Delta_H * sgn(dM)``.  The
  reference.  Compiled for the homogenized energy model (the same kernel the
  closed loop runs); a plain Python loop over ``model.step`` for other models.
* :class:`ExactInverse` -- exploits that the discretized model (14) is affine in
  H between switching events (slope ``model.slope``): it walks the sorted
  thresholds of the relays that switch in the direction of dM and solves each
  affine segment exactly (compiled).  Between events the error is round-off;
  where the target falls inside the jump of a relay switch it returns the
  switching field, and the error is bounded by that jump, at most
  :attr:`ExactInverse.jump_bound`.  By default it takes the side of the jump
  nearer the target (the threshold itself, relay switched, or the float just
  below it, relay not yet switched), which halves the bound.

The compiled kernels are those of :mod:`hystctl.models.relay_kernels`, the
one implementation of the relay physics.  Both keep the forward model's relay
state consistent: the state they are given is advanced to the returned field
exactly as the forward model would advance it, so running the forward model on
the returned fields reproduces the inverse's own predictions.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from hystctl.errors import ConfigError, SimulationError
from hystctl.models import relay_kernels as kern
from hystctl.models.hem import HomogenizedEnergyModel, RelayState


@dataclass
class InverseState:
    """State of an inverse: the forward model's state at the last returned field.

    Attributes
    ----------
    model_state : Any
        The forward model's state (a :class:`~hystctl.models.hem.RelayState`
        for the homogenized energy model), advanced to ``field``.
    field : float
        Last returned field H_prev [A/m].
    magnetization : float
        Forward-model magnetization M_prev at ``field`` [A/m].
    """

    model_state: Any
    field: float
    magnetization: float

    def copy(self) -> InverseState:
        return InverseState(self.model_state.copy(), float(self.field), float(self.magnetization))


def _as_signal(target_M: np.ndarray) -> np.ndarray:
    target = np.ascontiguousarray(target_M, dtype=float)
    if target.ndim != 1:
        raise ValueError(f"target magnetization must be one-dimensional, got shape {target.shape}")
    if not np.all(np.isfinite(target)):
        raise ValueError("target magnetization must be finite")
    return target


class Algorithm1Inverse:
    """Algorithm 1 of Section 2.2: stepwise field search plus linear interpolation.

    Parameters
    ----------
    model : HomogenizedEnergyModel
        Forward model (14) (any model with ``initial_state``/``step`` works).
    field_step : float
        Delta-H, the field increment of the search [A/m]; positive.
    max_steps : int
        Safety limit on the search steps of one call; exceeding it (a target
        beyond what the model reaches) raises :class:`~hystctl.errors.SimulationError` [-].

    Notes
    -----
    M_prev is the forward model's magnetization at H_prev (not the previous
    target), so the search starts where the model is.  For dM = 0 the published
    loop would never terminate (sgn(0) = 0); H_prev is returned.

    Examples
    --------
    The field that drives the model (14) along a target magnetization, and the
    inversion error d of Figure 7 (about 1 % of the target with 64 x 64 relays and
    Delta-H = 50 A/m):

    >>> import numpy as np
    >>> from hystctl import TERFENOL_D, Algorithm1Inverse, HomogenizedEnergyModel
    >>> from hystctl import QuadratureSettings
    >>> model = HomogenizedEnergyModel(TERFENOL_D, QuadratureSettings(64, 64))
    >>> target = 2e5 * np.sin(np.linspace(0.0, 2.0 * np.pi, 101))  # M [A/m]
    >>> inverse = Algorithm1Inverse(model, field_step=50.0)
    >>> field = inverse.invert(target)  # H [A/m]
    >>> d = model.magnetization(field, state=model.initial_state(0.0)) - target
    >>> bool(np.max(np.abs(d)) < 0.02 * 2e5)
    True
    """

    def __init__(
        self, model: HomogenizedEnergyModel, field_step: float, max_steps: int = 10_000_000
    ) -> None:
        if not (isinstance(field_step, (int, float)) and math.isfinite(field_step)
                and field_step > 0):
            raise ConfigError(
                f"Algorithm1Inverse.field_step = {field_step!r} [A/m] must be positive and finite"
            )
        self.model = model
        self.field_step = float(field_step)
        self.max_steps = int(max_steps)
        #: Realized error M(H_new) - M_new of the last :meth:`step` [A/m].
        self.last_error = 0.0
        #: Realized errors of the last :meth:`invert`, one per sample [A/m].
        self.last_errors = np.empty(0)
        #: |M_tmp - M_last| across the final Delta-H step of the last :meth:`step`: it
        #: brackets both the target and the realized M, so it bounds the error [A/m].
        self.last_bracket = 0.0
        #: The brackets of the last :meth:`invert`, one per sample [A/m].
        self.last_brackets = np.empty(0)
        #: Forward-model evaluations (14) made by the last :meth:`invert` [-].
        self.last_evaluations = 0

    def initial_state(self, field: float = 0.0) -> InverseState:
        """The forward model's initial state at ``field`` [A/m], with its M."""
        st = self.model.initial_state(field)
        m = self.model.step(st, float(field))
        return InverseState(st, float(field), float(m))

    def step(self, state: InverseState, target_magnetization: float) -> float:
        """Field H_new [A/m] for M_new = ``target_magnetization`` [A/m] (Algorithm 1).

        Advances ``state`` to H_new.  Compiled
        (:func:`hystctl.models.relay_kernels.algorithm1_step`) for the
        homogenized energy model; a plain Python loop over ``model.step`` for
        any other model.
        """
        if not isinstance(self.model, HomogenizedEnergyModel):
            return self._step_generic(state, target_magnetization)
        m = self.model
        st: RelayState = state.model_state
        m_new = float(target_magnetization)
        h_new, m_at, n, bracket = kern.algorithm1_step(
            *m.relays.kernel_args, st.orientation, st.cache, st.field,
            m.slope, m.offset, m.jump_scale, m_new, self.field_step, self.max_steps,
        )
        if n < 0:
            raise self._not_reached(m_new, st.field)
        self.last_evaluations += n
        st.field = h_new
        state.field, state.magnetization = h_new, m_at
        self.last_error = m_at - m_new
        self.last_bracket = bracket
        return h_new

    def _not_reached(self, m_new: float, h_prev: float) -> SimulationError:
        return SimulationError(
            f"Algorithm 1 did not reach M = {m_new:.6g} A/m within {self.max_steps} "
            f"steps of {self.field_step:g} A/m from H = {h_prev:.6g} A/m; the target "
            "is out of the model's range or the field step is too small"
        )

    def _step_generic(self, state: InverseState, target_magnetization: float) -> float:
        """Algorithm 1 over any model's ``initial_state``/``step`` (plain Python loop)."""
        model = self.model
        m_new = float(target_magnetization)
        h_prev, m_prev = state.field, state.magnetization
        dm = m_new - m_prev
        if dm == 0.0:
            self.last_error = 0.0
            self.last_bracket = 0.0
            return h_prev
        sgn = 1.0 if dm > 0 else -1.0
        work = state.model_state.copy()
        h_tmp, m_tmp = h_prev, m_prev
        h_last, m_last = h_tmp, m_tmp
        n = 0
        # while sgn(dM)(M_new - M_tmp) >= 0: H_tmp += Delta_H sgn(dM); M_tmp by (14)
        while sgn * (m_new - m_tmp) >= 0.0:
            h_last, m_last = h_tmp, m_tmp
            h_tmp = h_tmp + self.field_step * sgn
            m_tmp = model.step(work, h_tmp)
            n += 1
            if n > self.max_steps:
                raise self._not_reached(m_new, h_prev)
        self.last_evaluations += n
        # H_new by linear interpolation between the last two predicted points
        h_new = h_last + (m_new - m_last) * (h_tmp - h_last) / (m_tmp - m_last)
        m_at = model.step(state.model_state, h_new)  # monotone from H_prev: same as the walk
        state.field, state.magnetization = float(h_new), float(m_at)
        self.last_error = float(m_at - m_new)
        self.last_bracket = abs(m_tmp - m_last)
        return float(h_new)

    def invert(self, target_M: np.ndarray, field0: float = 0.0) -> np.ndarray:
        """Fields [A/m] realizing the magnetization signal ``target_M`` [A/m] from ``field0``."""
        target = _as_signal(target_M)
        state = self.initial_state(field0)
        out = np.empty_like(target)
        errors = np.empty_like(target)
        brackets = np.empty_like(target)
        self.last_evaluations = 0
        if isinstance(self.model, HomogenizedEnergyModel):
            m = self.model
            st: RelayState = state.model_state
            mag = np.empty_like(target)
            total = kern.algorithm1_trajectory(
                *m.relays.kernel_args, st.orientation, st.cache, st.field,
                m.slope, m.offset, m.jump_scale, target, self.field_step, self.max_steps,
                out, mag, brackets,
            )
            if total < 0:
                k = -total - 1
                raise self._not_reached(float(target[k]), float(out[k - 1]) if k else field0)
            self.last_evaluations = total
            errors = mag - target
        else:
            for k in range(target.size):
                out[k] = self.step(state, float(target[k]))
                errors[k] = self.last_error
                brackets[k] = self.last_bracket
        self.last_errors = errors
        self.last_brackets = brackets
        return out


    def invert_full_sum(self, target_M: np.ndarray, field0: float = 0.0) -> np.ndarray:
        """:meth:`invert` with every forward evaluation a full O(N) sum (14).

        The published cost model of Algorithm 1 (each step evaluates (14) over all
        relays), compiled: the same fields as :meth:`invert` to round-off, used as the
        speed reference of the inverses (``make bench``).  Sets ``last_evaluations``
        and ``last_errors``.
        """
        if not isinstance(self.model, HomogenizedEnergyModel):
            raise TypeError("invert_full_sum needs a HomogenizedEnergyModel")
        target = _as_signal(target_M)
        m = self.model
        st: RelayState = self.initial_state(field0).model_state
        out = np.empty_like(target)
        mag = np.empty_like(target)
        total = kern.algorithm1_full_sum_trajectory(
            *m.relays.kernel_args, st.orientation, st.cache, st.field,
            m.slope, m.offset, m.jump_scale, target, self.field_step, self.max_steps,
            out, mag,
        )
        if total < 0:
            k = -total - 1
            raise self._not_reached(float(target[k]), float(out[k - 1]) if k else field0)
        self.last_evaluations = total
        self.last_errors = mag - target
        return out


class ExactInverse:
    """Exact inverse of the discretized model (14), walking sorted relay thresholds.

    Parameters
    ----------
    model : HomogenizedEnergyModel
        Forward model (14).
    nearest_side : bool
        Where a target falls inside the jump of M at a relay switch, return the
        switching field on the side of the jump nearer the target (True: the
        threshold with the relay switched, or the largest float below it with the
        relay not switched; error <= half the jump) or always the threshold
        with the relay switched (False; error <= the jump) [-].

    Attributes
    ----------
    jump_bound : float
        Largest jump of M at a single relay switch, 2 jump_scale max(w_ij): the
        bound on the error where a target falls inside a jump [A/m].
    error_bound : float
        Bound on the realized error of this inverse: ``jump_bound / 2`` with
        ``nearest_side``, else ``jump_bound`` (plus round-off) [A/m].
    last_error : float
        Realized error M(H) - M_target of the last :meth:`step` [A/m].
    last_errors : ndarray
        Realized errors of the last :meth:`invert` [A/m].

    Examples
    --------
    The error is bounded by half the largest relay jump, whatever the target:

    >>> import numpy as np
    >>> from hystctl import TERFENOL_D, ExactInverse, HomogenizedEnergyModel
    >>> from hystctl import QuadratureSettings
    >>> model = HomogenizedEnergyModel(TERFENOL_D, QuadratureSettings(64, 64))
    >>> inverse = ExactInverse(model)
    >>> field = inverse.invert(2e5 * np.sin(np.linspace(0.0, 2.0 * np.pi, 101)))
    >>> bool(np.max(np.abs(inverse.last_errors)) <= inverse.error_bound)
    True
    >>> print(f"bound {inverse.error_bound:.3g} A/m")
    bound 1.99e+03 A/m
    """

    def __init__(self, model: HomogenizedEnergyModel, nearest_side: bool = True) -> None:
        if not isinstance(model, HomogenizedEnergyModel):
            raise TypeError(
                f"ExactInverse needs a HomogenizedEnergyModel (affine between switches), "
                f"got {type(model).__name__}; use Algorithm1Inverse for other models"
            )
        self.model = model
        self.nearest_side = bool(nearest_side)
        self.jump_bound = model.max_jump
        self.error_bound = 0.5 * self.jump_bound if self.nearest_side else self.jump_bound
        self.last_error = 0.0
        self.last_errors = np.empty(0)

    def initial_state(self, field: float = 0.0) -> InverseState:
        """The forward model's initial state at ``field`` [A/m], with its M."""
        st: RelayState = self.model.initial_state(field)
        m = self.model.step(st, float(field))
        return InverseState(st, float(field), float(m))

    def step(self, state: InverseState, target_magnetization: float) -> float:
        """Field [A/m] at which (14) reaches ``target_magnetization`` [A/m]; advances ``state``."""
        m = self.model
        st: RelayState = state.model_state
        h, m_at, _ = kern.exact_inverse_step(
            *m.relays.kernel_args, st.orientation, st.cache, st.field,
            m.slope, m.offset, m.jump_scale, float(target_magnetization), self.nearest_side,
        )
        st.field = h
        state.field, state.magnetization = h, m_at
        self.last_error = m_at - float(target_magnetization)
        return h

    def invert(self, target_M: np.ndarray, field0: float = 0.0) -> np.ndarray:
        """Fields [A/m] realizing the magnetization signal ``target_M`` [A/m] from ``field0``."""
        target = _as_signal(target_M)
        state = self.initial_state(field0)
        st: RelayState = state.model_state
        m = self.model
        out = np.empty_like(target)
        mag = np.empty_like(target)
        kern.exact_inverse_trajectory(
            *m.relays.kernel_args, st.orientation, st.cache, st.field,
            m.slope, m.offset, m.jump_scale, target, self.nearest_side, out, mag,
        )
        self.last_errors = mag - target
        self.last_error = float(self.last_errors[-1]) if target.size else 0.0
        return out
