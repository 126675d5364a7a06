"""One closed-loop run of a study and the helpers that turn runs into study rows."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from hystctl.control.analysis import response_at
from hystctl.control.analysis import sensitivity as loop_sensitivity
from hystctl.control.controller import Controller
from hystctl.experiments.simulate import (
    SimulateConfig,
    run_checked_simulation,
    simulation_summary,
)
from hystctl.models.hem import HomogenizedEnergyModel
from hystctl.plaindata import jsonable
from hystctl.runtime import Runner, in_process
from hystctl.simulation.closed_loop import ClosedLoopResult, TrackingTrace, inverse_cost


def _row(summary: dict, **extra: object) -> dict:
    """One study row from a run's summary (:func:`execute_run`): the run's metrics, its
    verdict, and its settled and ensemble columns where those checks ran
    (``ensemble_<col>_<median|min|max>_um``, ``ensemble_n``)."""
    row = dict(extra)
    row.update({k: summary.get(k) for k in ROW_METRICS})
    if summary.get("settled") is not None:
        row.update({k: summary.get(k) for k in ("settled_max_error_um", "settled_rms_error_um",
                                                "settled", "settled_meets_tolerance")})
    if summary.get("ensemble_verdict") is not None:
        row.update({"ensemble_n": summary["ensemble_max_error_um"]["n"],
                    "ensemble_passing": summary["ensemble_members_passing"]})
        for col in ("max", "rms", "hold_max"):
            st = summary[f"ensemble_{col}_error_um"]
            row.update({f"ensemble_{col}_{k}_um": st[k] for k in ("median", "min", "max")})
    return row


def _with(cfg: SimulateConfig, **sections: dict) -> SimulateConfig:
    """A copy of ``cfg`` with fields of its sections replaced."""
    changes = {name: dataclasses.replace(getattr(cfg, name), **values)
               for name, values in sections.items()}
    return dataclasses.replace(cfg, **changes)


def sensitivity(controller: Controller, sim: SimulateConfig, frequency: float) -> complex:
    """S = 1 / (1 + P K) of ``sim``'s linear loop at ``frequency`` [Hz]
    (:func:`hystctl.control.analysis.sensitivity`); T = 1 - S."""
    return loop_sensitivity(sim.transducer, controller, frequency)


def sensitivity_bound(error_gain: float, error_pole: float, control_weight: float,
                      sim: SimulateConfig, frequency: float) -> float:
    """Best |S| the reference channel allows: 1 / (1 + |W_e P / W_u|^2) at ``frequency``.

    The pointwise minimum over S of |W_e S|^2 + |W_u (1 - S) / P|^2 (the r -> (z_e, z_u)
    part of the cost, in which the W_r gain cancels); W_e = gain / (s + pole) [1].
    """
    s = 2j * math.pi * frequency
    ratio = abs(error_gain / (s + error_pole) * response_at(*sim.transducer.state_space(),
                                                            frequency) / control_weight)
    return float(1.0 / (1.0 + ratio**2))


@dataclass(frozen=True)
class StudyRun:
    """One closed-loop run of a study: a pure function of its fields (and the seed in
    ``config.noise``), so the run engine may compute it on any worker.

    Attributes
    ----------
    config : SimulateConfig
        The run's config; its ``checks`` section says which checks run with it [-].
    case : str
        Disturbance case [-].
    controller : Controller
        The controller [-].
    trace : bool
        Also return the run's :class:`TrackingTrace` (at most :data:`TRACE_POINTS`
        samples), for a tracking figure [-].
    inverse_cost : tuple or None
        ``delta-h``: (inverse, Delta-H [A/m], timing repeats); also measure the inverse's
        cost per sample on the run's own command signal M_0 + u [-].
    """

    config: SimulateConfig
    case: str
    controller: Controller
    trace: bool = False
    inverse_cost: tuple[str, float, int] | None = None

    def execute(self) -> dict:
        """:func:`execute_run` of this run (a :class:`~hystctl.runtime.Job`)."""
        return execute_run(self)


#: Samples a run's tracking trace keeps for its figure (every k-th sample) [-].
TRACE_POINTS = 6000

#: A study's runs go to a :data:`hystctl.runtime.Runner` (each :class:`StudyRun` is a job):
#: :func:`in_process_runner` runs them here; the CLI hands in the run engine
#: (:mod:`hystctl.runs`: local worker processes or a Dask cluster).

#: The metric columns of a study row (:func:`_row`), as a run's summary names them.
ROW_METRICS = ("max_error_um", "rms_error_um", "hold_max_error_um", "meets_tolerance",
               "unstable", "stopped_at_s", "max_abs_d_A_per_m", "verdict")
FAILED_ROW = {"meets_tolerance": False, "unstable": False, "verdict": "failed"}


def execute_run(run: StudyRun, source: str = "study run") -> dict:
    """The JSON summary of one study run (``hystctl simulate --json``'s keys, plus the
    ``trace`` and the ``inverse_*`` cost where asked), as plain data."""
    cfg = run.config
    res = run_checked_simulation(cfg, run.case, run.controller)
    out = simulation_summary(res, run.case, run.controller.kind, source)
    if run.trace:
        out["trace"] = TrackingTrace.of(res, TRACE_POINTS).as_dict()
    if run.inverse_cost is not None:
        inverse, step, repeats = run.inverse_cost
        model = HomogenizedEnergyModel(cfg.inverse_material or cfg.material, cfg.quadrature)
        targets = res.bias_magnetization + res.u[np.isfinite(res.u)]
        cost = inverse_cost(model, cfg.loop.bias_field, targets, inverse,
                            step if inverse == "algorithm1" else 1.0, repeats)
        out.update({"inverse_us_per_sample": cost["us_per_sample"],
                    "inverse_us_spread": cost["us_per_sample_spread"],
                    "timing_repeats": cost["timing_repeats"],
                    "evaluations_per_sample": cost["evaluations_per_sample"],
                    "inverse_max_abs_error_A_per_m": cost["max_abs_error"]})
    return jsonable(out)


def in_process_runner(advance: Callable[[int], None] | None = None) -> Runner:
    """The :data:`~hystctl.runtime.Runner` that runs the study's runs here, one after
    another; a run that raises is recorded (:func:`hystctl.runtime.guarded`), as the run
    engine records it."""
    return in_process(advance)


def _unchecked(cfg: SimulateConfig) -> SimulateConfig:
    """``cfg`` with every check off: the plain run of :func:`run_simulation`."""
    return _with(cfg, checks={"halved_step": False, "no_tone": False, "settled": False,
                              "ensemble": "never"})


def _num(value: Any) -> float:
    """A summary number (plain JSON: NaN is null) as a float [-]."""
    return math.nan if value is None else float(value)


def _run_in_order(runner: Runner, entries: list[tuple[dict, StudyRun | None]]
                  ) -> list[tuple[dict, dict | None]]:
    """(head, summary) per entry, in entry order: every run goes to ``runner`` in one
    batch; an entry without a run (its head is already the row, e.g. a missing
    controller) has summary None."""
    summaries = iter(runner([job for _, job in entries if job is not None]))
    return [(head, None if job is None else next(summaries)) for head, job in entries]


def _checked_rows(runner: Runner, entries: list[tuple[dict, StudyRun | None]],
                  extra: Callable[[dict], dict] | None = None) -> list[dict]:
    """:func:`_rows_of` the entries run by ``runner`` (:func:`_run_in_order`)."""
    return _rows_of(_run_in_order(runner, entries), extra)


def _rows_of(done: list[tuple[dict, dict | None]],
             extra: Callable[[dict], dict] | None = None) -> list[dict]:
    """One row per (head, summary), in order: the head, then the run's metrics
    (:func:`_row`), its halved-step columns and ``extra(summary)``; or the head and the
    run's error; or the head alone for an entry without a run."""
    rows = []
    for head, summary in done:
        if summary is None:
            rows.append(head)
        elif "error" in summary:
            rows.append({**head, "error": summary["error"]})
        else:
            rows.append(_row(summary, **head, **(extra(summary) if extra else {}),
                             **_convergence(summary)))
    return rows


_CONVERGENCE_COLS = ("halved_step_change", "converged", "convergence_measured",
                     "convergence_threshold", "roundoff_change", "convergence_probes")


def _result_row(result: ClosedLoopResult, kind: str, **extra: object) -> dict:
    """:func:`_row` of a run made here (the discrepancy study's ways and probes)."""
    return _row(jsonable(simulation_summary(result, result.case, kind, "in process")),
                **extra)


def _convergence(summary: dict) -> dict:
    """The halved-step columns of a run's summary, where the check ran."""
    if summary.get("converged") is None:
        return {}
    return {k: summary.get(k) for k in _CONVERGENCE_COLS}


def _without_no_tone(sim: SimulateConfig) -> SimulateConfig:
    """``sim`` with the no-tone re-run off: no study row reads its peak.

    The halved-step check, the settled run and the ensemble (for a run that is not
    converged) stay as ``sim.checks`` sets them, so no row states a one-member verdict
    for a non-converged run.
    """
    return _with(sim, checks={"no_tone": False})
