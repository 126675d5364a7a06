"""The small interface every hysteresis model implements.

A model exposes an explicit, copyable state and a single time step.  Forward
simulation (:meth:`HysteresisModel.magnetization`), inversion
(:mod:`hystctl.inverse`) and fitting (:mod:`hystctl.fitting`) are written once
against this interface, and the physical extensions that diagnosis adds
(rate dependence, thermal relaxation, other densities, ...) implement it too,
usually by wrapping a base model.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any, Protocol

import numpy as np


class ModelState(Protocol):
    """A model's mutable history.  ``copy()`` returns an independent snapshot."""

    def copy(self) -> ModelState: ...


class HysteresisModel(ABC):
    """A stateful, rate-aware field-to-magnetization operator H -> M.

    Subclasses implement :meth:`initial_state` and :meth:`step`; everything else
    is generic.  ``step`` mutates the state it is given and returns M at the new
    field, so that running the same drive twice from copies of one state gives
    identical results.
    """

    #: Short machine name of the model, used in results and the diagnosis catalogue.
    name: str = "model"

    @abstractmethod
    def initial_state(self, field: float = 0.0) -> Any:
        """State before the first sample, consistent with the applied ``field`` [A/m]."""

    @abstractmethod
    def step(self, state: Any, field: float, dt: float = 0.0) -> float:
        """Advance ``state`` to the applied ``field`` [A/m] over ``dt`` [s]; return M [A/m].

        Quasi-static models ignore ``dt``.
        """

    def strain(self, magnetization: np.ndarray) -> np.ndarray:
        """Magnetostriction for a magnetization history [1]; quadratic models override."""
        raise NotImplementedError(f"{type(self).__name__} has no strain model")

    def magnetization(
        self,
        field: np.ndarray,
        time: np.ndarray | None = None,
        state: Any | None = None,
    ) -> np.ndarray:
        """M [A/m] along a field history ``field`` [A/m] sampled at ``time`` [s].

        Starts from ``state`` (left untouched: a copy is advanced) or, if None,
        from :meth:`initial_state` at ``field[0]``.  ``time`` may be None for
        quasi-static drives, in which case ``dt = 0``.
        """
        field = np.asarray(field, dtype=float)
        st = self.initial_state(float(field[0])) if state is None else state.copy()
        dts = time_steps(field.size, time)
        out = np.empty_like(field)
        for k in range(field.size):
            out[k] = self.step(st, float(field[k]), float(dts[k]))
        return out

    def parameters_dict(self) -> dict[str, Any]:
        """The model's parameters as plain data, for results and provenance."""
        return {}


def time_steps(n: int, time: np.ndarray | None) -> np.ndarray:
    """dt before each sample: 0 for the first sample and for quasi-static data [s]."""
    if time is None:
        return np.zeros(n)
    time = np.asarray(time, dtype=float)
    if time.shape != (n,):
        raise ValueError(f"time has shape {time.shape}; expected ({n},) to match the field")
    return np.concatenate(([0.0], np.diff(time)))
