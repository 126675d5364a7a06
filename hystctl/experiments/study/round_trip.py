"""The ``round-trip`` study: a fitted model against the parameter set its data came from."""

from __future__ import annotations

import dataclasses
import math

from hystctl.control.controller import KINDS, Controller
from hystctl.errors import SimulationError
from hystctl.experiments.simulate import (
    DESIGN_FOR_CASE,
    SimulateConfig,
)
from hystctl.experiments.study.config import RoundTripStudy, StudyConfig, StudyResult
from hystctl.experiments.study.runs import StudyRun, _num, _row, _unchecked, in_process_runner
from hystctl.fitting.hem import hem_observable_parameters, hem_observables
from hystctl.models.parameters import HEMParameters, QuadratureSettings
from hystctl.runtime import Runner


def run_round_trip(config: StudyConfig, sim: SimulateConfig, fitted: HEMParameters,
                   fit_quadrature: QuadratureSettings, intervals: dict[str, tuple[float, float]],
                   truth: HEMParameters, controllers: dict[tuple[str, str], Controller],
                   runner: Runner | None = None) -> StudyResult:
    """The loop with the fitted model and with the known set, and the fit's uncertainty.

    Propagation: each quantity q of ``round_trip.quantities`` is moved, alone, to
    both ends of its 95 % interval (the others at the estimate; the fitted model's
    parameters rebuilt by :func:`hem_observable_parameters` in the fit's quadrature,
    so the loop sees the model the fit would have reported there), and
    Delta_q = max |peak(end) - peak(fit)| (an end at the bound 0 is taken at 1e-6 of
    the estimate).  ``uncertainty_um`` = sqrt(sum Delta_q^2)
    is the linearized 95 % half-width of the peak (independent quantities: the fit's
    observable coordinates are chosen to be nearly uncorrelated); ``worst_case_um`` =
    sum Delta_q bounds it whatever the correlations.  A group is ``consistent`` when
    |peak(fit) - peak(truth)| <= uncertainty_um.  The rod and the inverse are the
    same model in every run (no mismatch), as a user who fits their own rod has it.
    """
    rt = config.round_trip
    movable = [q for q in rt.quantities if q in intervals]
    jobs, plan = _round_trip_plan(rt, sim, fitted, fit_quadrature, intervals, truth,
                                  controllers)
    outs = (runner or in_process_runner())([j for _, j in jobs])
    for (head, _), out in zip(jobs, outs, strict=True):
        if "error" in out:
            raise SimulationError(f"round-trip {head}: {out['error']}")
    rows = [_row(out, **head) for (head, _), out in zip(jobs, outs, strict=True)]
    groups = [_round_trip_group(outs, *entry) for entry in plan]
    summary = {
        "consistent_groups": sum(g["consistent"] for g in groups),
        "groups_total": len(groups),
        "max_abs_difference_um": max(abs(g["difference_um"]) for g in groups),
        "propagated": movable,
        "not_propagated": [q for q in rt.quantities if q not in intervals],
        "groups": groups,
        "runs_total": len(rows),
    }
    return StudyResult("round-trip", rows, summary)


def _round_trip_plan(rt: RoundTripStudy, sim: SimulateConfig, fitted: HEMParameters,
                     fit_quadrature: QuadratureSettings,
                     intervals: dict[str, tuple[float, float]], truth: HEMParameters,
                     controllers: dict[tuple[str, str], Controller]
                     ) -> tuple[list[tuple[dict, StudyRun]], list[tuple]]:
    """The runs of :func:`run_round_trip` as (row head, run), and its plan: per kind and
    case (head, truth run, fit run, {q: (lower-end run, upper-end run)}) by run index."""
    estimate = hem_observables(fitted, fit_quadrature)
    movable = [q for q in rt.quantities if q in intervals]
    jobs: list[tuple[dict, StudyRun]] = []

    def job(params: HEMParameters, ctrl: Controller, head: dict, **labels: str) -> int:
        way = _unchecked(dataclasses.replace(sim, material=params, inverse_material=None))
        jobs.append(({**head, **labels}, StudyRun(way, str(head["case"]), ctrl)))
        return len(jobs) - 1

    plan = []  # (head, truth run, fit run, {q: (lower run, upper run)})
    for kind in KINDS:
        for case in rt.cases:
            ctrl = controllers[(kind, DESIGN_FOR_CASE[case])]
            head = {"case": case, "controller": kind}
            i_truth = job(truth, ctrl, head, model="truth", quantity="", end="")
            i_fit = job(fitted, ctrl, head, model="fit", quantity="", end="")
            ends: dict[str, list[int]] = {}
            for q in movable:
                for end, value in zip(("lower", "upper"), intervals[q], strict=True):
                    # an interval that reaches the physical bound 0 (every observable is
                    # positive) is evaluated just inside it
                    value = float(value) if value > 0 else 1e-6 * estimate[q]
                    moved = hem_observable_parameters(fitted, {**estimate, q: value},
                                                      fit_quadrature)
                    ends.setdefault(q, []).append(job(moved, ctrl, head,
                                                      model="fit-interval-end", quantity=q,
                                                      end=end))
            plan.append((head, i_truth, i_fit, ends))
    return jobs, plan


def _round_trip_group(outs: list[dict], head: dict, i_truth: int, i_fit: int,
                      ends: dict[str, list[int]]) -> dict:
    """One kind and case of :func:`run_round_trip`: the truth's and the fit's peaks, their
    difference and the fit's propagated uncertainty (``delta_<q>_um`` per quantity) [um]."""
    p_truth, p_fit = _num(outs[i_truth]["max_error_um"]), _num(outs[i_fit]["max_error_um"])
    deltas = {q: max(abs(_num(outs[i]["max_error_um"]) - p_fit) for i in idx)
              for q, idx in ends.items()}
    unc = math.sqrt(sum(d * d for d in deltas.values()))
    diff = p_fit - p_truth
    return {**head, "truth_max_error_um": p_truth, "fit_max_error_um": p_fit,
            "difference_um": diff, "uncertainty_um": unc,
            "worst_case_um": sum(deltas.values()),
            "consistent": bool(abs(diff) <= unc),
            **{f"delta_{q}_um": d for q, d in deltas.items()}}
