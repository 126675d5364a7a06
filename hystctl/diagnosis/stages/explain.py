"""Stage 7: what a person reads and what the figures show.

:func:`explain` writes the one-paragraph evidence (the chosen cause and why, the
``also`` causes, other accepted ones, the model-free hints, the held-out residual
against the noise floor, the regime; or why nothing earns its keep).
:func:`figure_data` collects the figure arrays: per-file signals and rates,
cross-correlations, dwells, loop areas and cycle energies (:func:`fingerprint_data`,
:func:`loop_area`), the binned static structure, the untestable causes.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from hystctl.diagnosis import evidence
from hystctl.diagnosis.catalogue import Signals, dwell_segments, static_structure
from hystctl.diagnosis.evidence import EvidenceSummary
from hystctl.diagnosis.stages.base import Base
from hystctl.diagnosis.stages.prepare import file_label
from hystctl.diagnosis.stages.results import AlsoCause, Candidate, ModelFit
from hystctl.diagnosis.stages.settings import DiagnosisSettings
from hystctl.diagnosis.statistics import DIFFERENCE_RHO_CLIP


def _adequacy(fit: ModelFit, who: str, noise_M: float, noise_rho: float) -> str:
    if not noise_M > 0:
        return ""
    ratio = fit.holdout_rmse_M / noise_M
    bound = noise_rho >= DIFFERENCE_RHO_CLIP
    text = (f"; {who} held-out M residual is {'at least ' if bound else ''}"
            f"{ratio:.1f}x the noise floor "
            f"({noise_M:.3g} A/m from sample-to-sample differences"
            + (", an upper bound: the differences are still dominated by a smooth "
               "misfit" if bound else "") + ")")
    if ratio >= 2.0:
        text += (", so structure remains that no testable cause explains on held-out "
                 "data" if who.startswith("the base") else ", so structure remains")
    return text


def explain(best: Candidate | None, accepted: Sequence[Candidate], also: Sequence[AlsoCause],
            candidates: Sequence[Candidate], base: Base, extended: ModelFit,
            ev: EvidenceSummary | None, settings: DiagnosisSettings) -> str:
    """Stage 7: the one-paragraph evidence a person reads."""
    hints = (f"; the model-free evidence hints {', '.join(ev.hinted)}" if ev is not None
             and ev.hinted else "")
    if best is not None:
        return _explain_named(best, accepted, also, base, extended, settings, hints)
    return _explain_none(candidates, base, settings, hints)


def _nonparametric_note(best: Candidate) -> str:
    """What the text says of a cause tested on the nonparametric static density."""
    if best.static_base != "nonparametric":
        return ""
    if "density refitted" not in best.variant:
        return (" (tested on the nonparametric static density, which itself improved on "
                "the parametric base)")
    return (" (tested on a nonparametric static density, its weights refitted with "
            f"{best.cause}'s parameters: the parametric base could not carry them)")


def _explain_named(best: Candidate, accepted: Sequence[Candidate], also: Sequence[AlsoCause],
                   base: Base, extended: ModelFit, settings: DiagnosisSettings,
                   hints: str) -> str:
    """The evidence when ``best`` is named."""
    others = [c.cause for c in accepted if c is not best and c.cause not in
              {a.cause for a in also if a.accepted}]
    return (
        f"{best.cause} explains the discrepancy: {best.reason}"
        + _nonparametric_note(best)
        + (f"; its fit also removes the fingerprints of "
           f"{', '.join(x for x in best.explains if x != best.cause)}"
           if len(best.explains) > 1 else "")
        + "".join(f"; also {a.cause}: {a.detail}" for a in also if a.accepted)
        + (f"; also accepted alone but not adding on top or ranked lower: "
           f"{', '.join(dict.fromkeys(others))}" if others else "")
        + hints
        + _adequacy(extended, "the extended model's", base.noise_M, base.noise_rho)
        + (f"; accepted in the misfit-dominated regime (no measurable noise floor: a "
           f"held-out gain >= {settings.misfit_gain:.0%} on every held-out file, or the "
           "model-free evidence and a smaller gain, replaced the noise-floor z and BIC "
           "margin)" if base.misfit else "")
        + "."
    )


def _explain_none(candidates: Sequence[Candidate], base: Base, settings: DiagnosisSettings,
                  hints: str) -> str:
    """The evidence when no extension is named."""
    untestable = [c.cause for c in candidates if c.status == "untestable"]
    failed = [c.cause for c in candidates if c.status == "failed"]
    return (
        f"No extension earns its keep: the base model's held-out RMSE is "
        f"{base.fit.holdout_rmse:.2%} of range"
        + ("" if not untestable else
           f"; untestable here: {', '.join(dict.fromkeys(untestable))} (see the table for "
           "what each needs)")
        + ("" if not failed else f"; failed fits: {', '.join(dict.fromkeys(failed))}")
        + hints
        + _adequacy(base.fit, "the base model's", base.noise_M, base.noise_rho)
        + (f"; misfit-dominated (no measurable noise floor): every testable cause was "
           f"refitted and none gained {settings.misfit_gain:.0%} on every held-out file"
           if base.misfit else "")
        + "."
    )


def figure_data(base: Base, extended, candidates: list, quad) -> dict:
    """What the figures show: per-file signals, the static structure, the untestable."""
    fp_data = fingerprint_data(base.st + base.sh, extended, quad)
    try:
        # the lognormal fingerprint's own view: binned residual per branch (training)
        centres, up, down, z = static_structure(base.st)
        fp_data["static"] = {"H": centres, "rising": up, "falling": down, "z": z}
    except (ValueError, ArithmeticError):
        pass
    fp_data["untestable"] = {c.cause: c.reason for c in candidates if c.status == "untestable"}
    return fp_data


def fingerprint_data(sigs: Sequence[Signals], extended: ModelFit, quad) -> dict:
    """Arrays for the fingerprint figures (no physics left for the figure code)."""
    out: dict = {"files": {}}
    for s in sigs:
        e = s.experiment
        d: dict = {"H": e.field, "residual_M": s.residual}
        if e.time is not None:
            d["t"] = e.time
            rates = s.rates()
            if rates is not None:
                d["dHdt"] = rates[2]
                d["dMdt"] = rates[0]
            # cross-correlation of the residual with the input rate, lags in samples
            r = s.residual - s.residual.mean()
            u = np.gradient(e.field, e.time)
            u = u - u.mean()
            maxlag = min(50, e.field.size // 4)
            lags = np.arange(-maxlag, maxlag + 1)
            den = math.sqrt(float(r @ r) * float(u @ u)) or 1.0
            cc = np.array([float(np.sum(r[max(0, -k):r.size - max(0, k)] *
                                        u[max(0, k):u.size - max(0, -k)])) for k in lags]) / den
            d["xcorr_lag_s"] = lags * float(np.median(np.diff(e.time)))
            d["xcorr"] = cc
            segs = dwell_segments(e)
            if segs:
                d["dwells"] = np.array(segs)
        if e.strain is not None and s.strain_at_data is not None:
            d["M"] = e.magnetization
            d["strain_residual_at_M"] = e.strain - s.strain_at_data
        if e.frequency is not None:
            d["frequency"] = e.frequency
        d["loop_area_data"] = loop_area(e.field, e.magnetization)
        d["loop_area_model"] = loop_area(e.field, s.m_model)
        ext_m = extended.model_M.get(file_label(e))
        if ext_m is not None:
            d["loop_area_extended"] = loop_area(e.field, ext_m)
            d["residual_M_extended"] = e.magnetization - ext_m
        if evidence.closed_cycles(e.field):
            # energy per cycle on the complete cycles, as the model-free evidence measures it
            d["energy_model"] = evidence.cycle_energy(e.field, s.m_model)
            if ext_m is not None:
                d["energy_extended"] = evidence.cycle_energy(e.field, ext_m)
        out["files"][file_label(e)] = d
    return out


def loop_area(h: np.ndarray, m: np.ndarray) -> float:
    """Enclosed area |closed integral of M dH| over the last drive period, approximated
    by the whole signal's |sum M dH| [A^2/m^2] (energy loss per volume / mu0)."""
    return float(abs(np.sum(0.5 * (m[1:] + m[:-1]) * np.diff(h))))
