"""Model-free evidence: what the loops themselves show, before any model is refitted.

A rate-independent model gives the same loop at every rate along the same field
path, a linear-in-amplitude hysteresis has no area, and a quasi-static model is
constant during a hold.  So, directly from the data:

* :func:`~hystctl.diagnosis.loops.loop_metrics` -- per loop: energy per cycle
  mu0 (-oint M dH), the coercive field, the remanence, the loop centre and the
  magnetization amplitude, each with a 95 % interval (:mod:`hystctl.diagnosis.loops`,
  with the noise model behind the intervals);
* :func:`~hystctl.diagnosis.loss.loss_separation` -- Bertotti's separation of the
  energy per cycle, W(f) = W_hyst + W_cl f + W_exc sqrt(f);
  :func:`~hystctl.diagnosis.loss.rate_contrast` -- the growth of the loop area from
  the lowest to the highest frequency; :func:`~hystctl.diagnosis.loss.rayleigh_fit`
  -- the Rayleigh region of small loops (:mod:`hystctl.diagnosis.loss`);
* :func:`~hystctl.diagnosis.drift.hold_drift` -- the drift of M during each hold
  against log time (:mod:`hystctl.diagnosis.drift`);
* :func:`~hystctl.diagnosis.lag.lag_discrimination` -- whether a faster loop differs
  from a slower one by a time delay (sensor) or by a field lag that follows dM/dt
  (dynamic loss), and :func:`~hystctl.diagnosis.lag.bertotti_integrals`
  (:mod:`hystctl.diagnosis.lag`).

This module runs all of them on one data set (:func:`collect`, grouping the
loops along the same field path with :func:`same_path_groups`) and turns them
into scores and hinted causes (:class:`EvidenceSummary`).  Every name of the
modules above is re-exported here (see ``__all__``); each module's docstring
says how its intervals are made.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy import stats

from hystctl.diagnosis.catalogue import CATALOGUE
from hystctl.diagnosis.causes.base import centred_loops
from hystctl.diagnosis.drift import HoldDrift, hold_drift, holds
from hystctl.diagnosis.lag import (
    STRONG_EVIDENCE,
    LagDiscrimination,
    bertotti_integrals,
    lag_discrimination,
)
from hystctl.diagnosis.loops import (
    BOOTSTRAP_REPLICATES,
    LEVEL,
    SMOOTHING_ORDER,
    Estimate,
    LoopMetrics,
    ar1_noise,
    closed_cycles,
    cycle_energy,
    loop_metrics,
    noise_model,
    noise_residual,
    same_path_groups,
    symmetric_drive,
)
from hystctl.diagnosis.loss import (
    FIT_REPLICATES,
    LOSS_TERMS,
    LossSeparation,
    RateContrast,
    RayleighFit,
    difference_estimate,
    loss_separation,
    rate_contrast,
    rayleigh_fit,
)
from hystctl.measurements import Experiment

__all__ = [
    # defined here
    "HINT_THRESHOLD", "EvidenceSummary", "RateGroup", "collect", "same_path_groups",
    # hystctl.diagnosis.loops
    "BOOTSTRAP_REPLICATES", "LEVEL", "SMOOTHING_ORDER", "Estimate", "LoopMetrics",
    "ar1_noise", "closed_cycles", "cycle_energy", "loop_metrics", "noise_model",
    "noise_residual",
    # hystctl.diagnosis.loss
    "FIT_REPLICATES", "LOSS_TERMS", "LossSeparation", "RateContrast", "RayleighFit",
    "difference_estimate", "loss_separation", "rate_contrast", "rayleigh_fit",
    # hystctl.diagnosis.drift
    "HoldDrift", "hold_drift", "holds",
    # hystctl.diagnosis.lag
    "STRONG_EVIDENCE", "LagDiscrimination", "bertotti_integrals", "lag_discrimination",
]

HINT_THRESHOLD = 5.0
"""Score above which a cause is hinted (z-scores and log likelihood ratios alike) [1]."""


@dataclass(frozen=True)
class RateGroup:
    """Loops along the same field path at different frequencies.

    Attributes
    ----------
    loops : tuple of LoopMetrics
        By increasing frequency [-].
    contrast : RateContrast
    separation : LossSeparation or None
        With three or more frequencies [-].
    lag : LagDiscrimination
        Lowest against highest frequency [-].
    """

    loops: tuple[LoopMetrics, ...]
    contrast: RateContrast
    separation: LossSeparation | None
    lag: LagDiscrimination


@dataclass(frozen=True)
class EvidenceSummary:
    """The model-free evidence of a data set and the causes it hints at.

    Attributes
    ----------
    loops : tuple of LoopMetrics
        Every periodic experiment with a complete cycle [-].
    rate_groups : tuple of RateGroup
        Same field path, two or more frequencies [-].
    holds : tuple of HoldDrift
        Every hold of every timed experiment [-].
    centre : Estimate or None
        Inverse-variance mean of the centres of the symmetric loops [A/m].
    scores : dict
        Cause -> score [1]: ``rate_dependence`` / ``sensor_delay``: the largest
        rate-contrast z of a group whose lag test does not point to the other
        cause; ``thermal_relaxation``: the largest |slope / standard error| of a
        hold; ``sensor_offset``: |centre| / its standard error.
    rayleigh : RayleighFit or None
        The amplitude law of the symmetric loops at the lowest frequency (or untimed),
        where two or more amplitudes differ (:func:`rayleigh_fit`) [-].
    """

    loops: tuple[LoopMetrics, ...]
    rate_groups: tuple[RateGroup, ...]
    holds: tuple[HoldDrift, ...]
    centre: Estimate | None
    scores: dict[str, float]
    rayleigh: RayleighFit | None = None

    @property
    def hinted(self) -> tuple[str, ...]:
        """Causes whose score exceeds :data:`HINT_THRESHOLD`, highest first."""
        ranked = sorted(self.scores.items(), key=lambda kv: (-kv[1], kv[0]))
        return tuple(c for c, s in ranked if s > HINT_THRESHOLD)

    def as_dict(self) -> dict:
        """A JSON-ready view: per loop, per rate group (growth, separation, lag), holds."""
        def est(x):
            return None if x is None else x.as_dict()

        loops = [{"name": lp.name, "frequency_Hz": lp.frequency,
                  "field_amplitude_A_per_m": lp.field_amplitude,
                  "energy_per_cycle_J_per_m3": est(lp.energy_per_cycle),
                  "coercive_field_A_per_m": est(lp.coercive_field),
                  "remanence_A_per_m": est(lp.remanence), "centre_A_per_m": est(lp.centre),
                  "cycles": lp.cycles} for lp in self.loops]
        groups = []
        for g in self.rate_groups:
            c, sep, lag = g.contrast, g.separation, g.lag
            groups.append({
                "loops": [lp.name for lp in g.loops],
                "frequencies_Hz": [lp.frequency for lp in g.loops],
                "energy_growth_J_per_m3": est(c.energy_growth),
                "relative_growth": c.relative_growth,
                "coercive_growth_A_per_m": est(c.coercive_growth), "growth_z": c.z_score,
                "loss_separation": None if sep is None else {
                    "hysteresis_J_per_m3": est(sep.hysteresis),
                    "classical_J_per_m3_Hz": est(sep.classical),
                    "excess_J_per_m3_Hz_half": est(sep.excess), "chi2": sep.chi2,
                    "dof": sep.dof},
                "lag": {"preferred": lag.preferred, "log_evidence": lag.log_evidence,
                        "lag_evidence": lag.lag_evidence, "delay_s": lag.delay,
                        "dynamic_exponent": lag.dynamic_exponent,
                        "dynamic_coefficient": lag.dynamic_coefficient},
            })
        holds = [{"slope_A_per_m_per_efold": est(d.slope)} for d in self.holds]
        ray = self.rayleigh
        rayleigh = None if ray is None else {
            "amplitudes_A_per_m": list(ray.amplitudes),
            "initial_susceptibility": est(ray.initial_susceptibility),
            "rayleigh_constant_m_per_A": est(ray.rayleigh_constant),
            "loss_constant_m_per_A": est(ray.loss_constant),
            "loss_exponent": est(ray.loss_exponent), "rayleigh_region": ray.consistent}
        return {"loops": loops, "rate_groups": groups, "holds": holds, "rayleigh": rayleigh,
                "centre_A_per_m": est(self.centre), "scores": dict(self.scores),
                "hinted": list(self.hinted), "hint_threshold": HINT_THRESHOLD}


def _centre(metrics: dict[int, LoopMetrics], experiments: Sequence[Experiment]
            ) -> Estimate | None:
    """Inverse-variance mean of the centres of the centred loops that span the widest
    field (:func:`~hystctl.diagnosis.causes.base.centred_loops`): a minor loop's centre
    depends on the history it was reached from, so only these say where the material's
    zero is."""
    sym = [metrics[k] for k in centred_loops(experiments)]
    if not sym:
        return None
    se = np.array([max(lp.centre.standard_error, 1e-300) for lp in sym])
    w = 1.0 / se**2
    value = float(np.sum(w * [lp.centre.value for lp in sym]) / np.sum(w))
    half = stats.norm.ppf(0.5 + LEVEL / 2) / math.sqrt(float(np.sum(w)))
    return Estimate(value, value - half, value + half)


def collect(experiments: Sequence[Experiment], seed: int = 0) -> EvidenceSummary:
    """:class:`EvidenceSummary` of a data set (every test the data allow)."""
    exps = list(experiments)
    periodic = [k for k, e in enumerate(exps) if closed_cycles(e.field)]
    metrics = {k: loop_metrics(exps[k], seed=seed) for k in periodic}
    groups = _rate_groups(exps, metrics, seed)
    holds = tuple(d for e in exps if e.time is not None for d in hold_drift(e))
    centre = _centre(metrics, exps)
    # each cause's own score (its record's ``evidence``, in its module), catalogue order
    scores = {c.name: c.evidence(tuple(groups), holds, centre)
              for c in CATALOGUE.values() if c.evidence is not None}
    return EvidenceSummary(tuple(metrics[k] for k in periodic), tuple(groups), holds, centre,
                           scores, _amplitude_law([metrics[k] for k in periodic],
                                                  [exps[k] for k in periodic], seed))


def _rate_groups(exps: Sequence[Experiment], metrics: dict[int, LoopMetrics],
                 seed: int) -> list[RateGroup]:
    """The :class:`RateGroup` of each group of :func:`same_path_groups`."""
    groups = []
    for g in same_path_groups(exps):
        loops = tuple(metrics[k] for k in g)
        sep = loss_separation(loops, seed=seed) if len(loops) >= 3 else None
        groups.append(RateGroup(loops, rate_contrast(loops), sep,
                                lag_discrimination(exps[g[0]], exps[g[-1]])))
    return groups


def _amplitude_law(loops: Sequence[LoopMetrics], experiments: Sequence[Experiment],
                   seed: int) -> RayleighFit | None:
    """The Rayleigh fit over the symmetric loops at the lowest drive frequency (or
    untimed), where two or more amplitudes differ; None otherwise."""
    sym = [(lp, e) for lp, e in zip(loops, experiments, strict=True) if symmetric_drive(e)]
    freqs = [lp.frequency for lp, _ in sym if lp.frequency]
    slow = min(freqs) if freqs else None
    chosen = [lp for lp, _ in sym if lp.frequency == slow or lp.frequency is None]
    if len({round(lp.field_amplitude, 9) for lp in chosen}) < 2:
        return None
    try:
        return rayleigh_fit(chosen, seed=seed)
    except (ValueError, ArithmeticError, np.linalg.LinAlgError):
        return None
