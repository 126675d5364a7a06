"""Sensor effects on a nonparametric relay density, its weights refitted with them
(:class:`OffsetDensityFitter`, :class:`DelayDensityFitter`).

Why (issue 10, item 4; issue 25).  Where the parametric HEM cannot fit the static loop
(a Jiles-Atherton, a Bouc-Wen or a measured loop), an offset or a delay fitted on top of
it, or of a density fitted without it, spends its parameter on the static misfit or is
absorbed by the free weights.  Fitted together with the weights, the density takes the
static shape and the sensor parameter what the relays cannot carry.

* A sensor offset: M + offset is linear in the weights and the offset together; the two
  are one NNLS fit.
* A sensor delay: the sensor reads M(t - tau_d), the linear interpolation of the relays'
  output at that time, so at fixed tau_d M is linear in the weights, the columns those
  of the static density shifted in time (computed once); tau_d minimizes the training
  cost on a log grid refined by Brent (:func:`~.dynamic_density.log_search`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from hystctl.diagnosis import density as dens
from hystctl.diagnosis.dynamic_density import (
    OneParameterFitter,
    OnRelays,
    SmearedGrid,
    WeightProfile,
)
from hystctl.measurements import Experiment
from hystctl.models.base import HysteresisModel
from hystctl.models.extensions import SensorDelay, SensorOffset
from hystctl.models.nonparametric import NonparametricRelayModel, RelayWeights


@dataclass(frozen=True)
class OffsetDensity(OnRelays):
    """A fitted density with a constant offset of the measured M.

    Attributes
    ----------
    relays : RelayWeights
        The relay population, its own M_0 zero [A/m].
    offset : float
        The constant added to the model's M [A/m].
    penalty, effective_dof, cost, evaluations
        As :class:`~.dynamic_density.DynamicDensity`.
    """

    relays: RelayWeights
    offset: float
    penalty: float
    effective_dof: float
    cost: float
    evaluations: int

    def model(self) -> HysteresisModel:
        """The relays seen through the offset sensor (offset 0: the static relays)."""
        return SensorOffset(self.static, self.offset) if self.offset else self.static


class OffsetDensityFitter:
    """The density and a constant M offset fitted together, to one set of training files.

    A density fitted alone bends to carry part of an offset (on the Jiles-Atherton
    offset set 1000 it left -683 of the hidden -4774 A/m to an offset fitted on top of
    it); fitted together, a relay density cannot: at the tips of a saturating loop every
    relay is up (down), so its M is point-symmetric there, M(H_max) = -M(-H_max), which a
    constant breaks.  The model is exactly linear in (weights, chi, offset): the offset
    is a pair of non-negative columns +1 and -1 of the NNLS (``fit_offset`` of
    :func:`~hystctl.diagnosis.density.fit_density`).  The penalty is the static fit's,
    chosen by its cross-validation, and held, so that the two differ by the offset only.

    Parameters
    ----------
    train : sequence of Experiment
        Training files.
    settings : DensitySettings or None
        As :class:`~.dynamic_density.DynamicDensityFitter` (``fit_offset`` is set here) [-].
    """

    def __init__(self, train: Sequence[Experiment],
                 settings: dens.DensitySettings | None = None) -> None:
        self.train = list(train)
        self.settings = settings or dens.DensitySettings(history="as_recorded",
                                                         weighting="pooled")
        self.span = float(np.ptp(np.concatenate([e.magnetization for e in self.train])))
        self.evaluations = 0
        self._static = self._record(dens.fit_density(
            self.train, replace(self.settings, fit_offset=False)))

    def _record(self, fit: dens.DensityFit) -> OffsetDensity:
        self.evaluations += len(fit.penalties) * len(fit.folds) + 1
        relays = replace(fit.weights, offset=0.0)
        model = SensorOffset(NonparametricRelayModel(relays), fit.weights.offset)
        cost = sum(float(np.sum(((model.magnetization(e.field, e.time) - e.magnetization)
                                 / self.span) ** 2)) for e in self.train)
        return OffsetDensity(relays, float(fit.weights.offset), fit.penalty,
                             fit.effective_dof, cost, self.evaluations)

    def static(self) -> OffsetDensity:
        """The density without the offset (the static base) [-]."""
        return self._static

    def fit(self) -> OffsetDensity:
        """The weights and the offset together, at the static fit's penalty [-]."""
        return self._record(dens.fit_density(self.train, replace(
            self.settings, fit_offset=True, penalties=(self._static.penalty,), refine=False)))


@dataclass(frozen=True)
class DelayDensity(OnRelays):
    """A fitted density read through a sensor lag.

    Attributes
    ----------
    relays : RelayWeights
        The sub-relay population [A/m].
    delay : float
        tau_d: the sensor reads M(t - tau_d) [s].
    penalty, effective_dof, cost, evaluations
        As :class:`~.dynamic_density.DynamicDensity`.
    """

    relays: RelayWeights
    delay: float
    penalty: float
    effective_dof: float
    cost: float
    evaluations: int

    def model(self) -> HysteresisModel:
        """The relays seen through the lagging sensor (tau_d = 0: the static relays)."""
        return SensorDelay(self.static, self.delay) if self.delay > 0 else self.static


def shifted(columns: np.ndarray, time: np.ndarray, delay: float) -> np.ndarray:
    """``columns`` (n, R) read at t - ``delay`` by linear interpolation, as
    :class:`~hystctl.models.extensions.SensorDelay` reads the model's output (the first
    row before the record starts) [1]."""
    t = np.asarray(time, dtype=float)
    if delay <= 0:
        return columns
    x = np.clip(t - delay, t[0], t[-1])
    k = np.clip(np.searchsorted(t, x, side="right") - 1, 0, t.size - 2)
    span = t[k + 1] - t[k]
    w = np.where(span > 0, (x - t[k]) / np.where(span > 0, span, 1.0), 0.0)
    return columns[k] * (1.0 - w)[:, None] + columns[k + 1] * w[:, None]


class _DelayProfile(WeightProfile):
    """At fixed tau_d the design is the static columns (and H) read at t - tau_d."""

    def __init__(self, train: Sequence[Experiment], grid: SmearedGrid) -> None:
        super().__init__(train, grid)
        self.static_design = [np.hstack([grid.columns(np.asarray(e.field, dtype=float)),
                                         np.asarray(e.field, dtype=float)[:, None]])
                              / self.span for e in self.train]

    def _design(self, *p: float) -> list[np.ndarray]:
        (delay,) = p
        return [shifted(a, e.time, delay) for a, e in
                zip(self.static_design, self.train, strict=True)]

    def _record(self, relays: RelayWeights, p: tuple[float, ...], penalty: float,
                effective_dof: float) -> DelayDensity:  # type: ignore[override]
        return DelayDensity(relays=relays, delay=p[0], penalty=penalty,
                            effective_dof=effective_dof, cost=math.nan, evaluations=0)


class DelayDensityFitter(OneParameterFitter):
    """The density and a sensor delay tau_d [s], fitted together to one set of training
    files (:class:`~.dynamic_density.OneParameterFitter`).

    A delay on a fixed density spends tau_d on the density's static misfit where the
    base cannot fit the loop (on Bouc-Wen delay sets the delay fitted on the HEM was 3-4
    times the hidden one, and the held-out 16 Hz loop worse); fitted with the weights,
    the density takes the static shape and the delay the time shift alone.  tau_d: the
    best of a log grid of 7 points over the bounds, then bounded Brent in log(tau_d)
    between that point's neighbours.
    """

    profile_type = _DelayProfile
    what = "delay"
    points = 7
