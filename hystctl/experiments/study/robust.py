"""The ``robust`` study: a seeded search over the weights the paper leaves open."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from hystctl.control.controller import KINDS, Controller
from hystctl.experiments.simulate import (
    SimulateConfig,
    run_simulation,
)
from hystctl.experiments.study.config import RobustStudy, StudyConfig, StudyResult
from hystctl.experiments.study.tracking import run_mismatch
from hystctl.runtime import Runner, in_process


def robust_candidates(study: RobustStudy) -> list[dict[str, float]]:
    """The candidates' varied weights: {} (the config itself), then seeded log-uniform
    draws of every key of ``study.ranges``."""
    rng = np.random.default_rng(study.seed)
    out: list[dict[str, float]] = [{}]
    for _ in range(study.candidates - 1):
        out.append({k: float(math.exp(rng.uniform(math.log(lo), math.log(hi))))
                    for k, (lo, hi) in study.ranges.items()})
    return out




def design_summary(config: StudyConfig, sim: SimulateConfig, controller: Controller
                   ) -> dict:
    """One design of ``study robust``: its nominal case i and ii peaks and its mismatch
    distribution over ``config.mismatch`` (draws and all) [um, 1]."""
    nominal = {case: run_simulation(sim, case, controller).metrics.max_error_um
               for case in ("case-i", "case-ii")}
    s = run_mismatch(config, sim, controller).summary
    return {"nominal_case_i_um": nominal["case-i"], "nominal_case_ii_um": nominal["case-ii"],
            "fraction_meeting_tolerance": s["fraction_meeting_tolerance"],
            "median_max_error_um": s["median_max_error_um"],
            "p95_max_error_um": s["p95_max_error_um"],
            "worst_max_error_um": s["worst_max_error_um"], "draws": s["draws"]}


@dataclass(frozen=True)
class DesignRun:
    """One design of ``study robust``, a :class:`~hystctl.runtime.Job`: synthesize from
    ``synth`` (case ii's weighting, ``structure``), then :func:`design_summary`.

    Attributes
    ----------
    synth : SynthConfig
        The candidate's synthesis config [-].
    kind : str
        Controller kind [-].
    structure : str
        Controller structure [-].
    study : StudyConfig
        Its ``mismatch`` section holds the draws [-].
    sim : SimulateConfig
        The loop [-].
    """

    synth: Any
    kind: str
    structure: str
    study: StudyConfig
    sim: SimulateConfig

    def execute(self) -> dict:
        from hystctl.experiments.synth import run_synth

        ctrl = run_synth(self.synth, self.kind, "ii",
                         structure=self.structure).synthesis.controller
        return design_summary(self.study, self.sim, ctrl)


def _robust_designs(r: RobustStudy, synth_config: Any,
                    vary_key: Callable[[Any, str, float], Any],
                    candidates: list[dict[str, float]], mm: StudyConfig,
                    sim: SimulateConfig) -> tuple[list[DesignRun], list[dict]]:
    """Stage 1 of :func:`run_robust`: one design per candidate and kind, with its row
    head (candidate, controller, the varied weights)."""
    designs, heads = [], []
    for i, values in enumerate(candidates):
        synth = synth_config
        for key, value in values.items():
            synth = vary_key(synth, key, value)
        for kind in KINDS:
            designs.append(DesignRun(synth, kind, r.structure, mm, sim))
            heads.append({"candidate": i, "controller": kind, **values})
    return designs, heads


def _robust_rows(heads: list[dict], summaries: list[dict]
                 ) -> tuple[list[dict], dict[int, dict[str, dict]]]:
    """Stage 2 of :func:`run_robust`: a row per design (its error where its synthesis
    failed) and the successful rows by candidate and kind."""
    rows: list[dict] = []
    by_candidate: dict[int, dict[str, dict]] = {}
    for head, summary in zip(heads, summaries, strict=True):
        if "error" in summary:
            rows.append({**head, "error": str(summary["error"])[:200]})
            continue
        row = {**head, **summary}
        rows.append(row)
        by_candidate.setdefault(head["candidate"], {})[head["controller"]] = row
    return rows, by_candidate


def _robust_summary(r: RobustStudy, candidates: list[dict[str, float]],
                    by_candidate: dict[int, dict[str, dict]], tol: float) -> dict[str, Any]:
    """Stage 3 of :func:`run_robust`: the admissible candidates (both kinds: nominal case
    i at most 1 um, case ii within ``tol`` [um]), the best by its smaller fraction, and the
    baseline's fractions."""
    scored = []
    for i, kinds in by_candidate.items():
        if len(kinds) < 2:
            continue
        ok = all(k["nominal_case_i_um"] <= 1.0 and k["nominal_case_ii_um"] <= tol
                 for k in kinds.values())
        scored.append((ok, min(k["fraction_meeting_tolerance"] for k in kinds.values()), i))
    admissible = [x for x in scored if x[0]]
    best = max(admissible, key=lambda x: (x[1], -x[2]), default=None)
    summary: dict[str, Any] = {
        "candidates": r.candidates, "draws": r.draws, "structure": r.structure,
        "seed": r.seed, "varied": ", ".join(r.ranges),
        "admissible_candidates": len(admissible),
        "best": None if best is None else best[2],
        "best_fraction_min": None if best is None else best[1],
        "baseline_fraction_h2": by_candidate.get(0, {}).get("h2", {}).get(
            "fraction_meeting_tolerance"),
        "baseline_fraction_hinf": by_candidate.get(0, {}).get("hinf", {}).get(
            "fraction_meeting_tolerance"),
    }
    if best is not None:
        for kind, row in by_candidate[best[2]].items():
            summary[f"best_fraction_{kind}"] = row["fraction_meeting_tolerance"]
            summary[f"best_nominal_case_i_{kind}_um"] = row["nominal_case_i_um"]
            summary[f"best_nominal_case_ii_{kind}_um"] = row["nominal_case_ii_um"]
        summary["best_weights"] = dict(candidates[best[2]])
    return summary


def run_robust(config: StudyConfig, sim: SimulateConfig, synth_config: Any,
               vary_key: Callable[[Any, str, float], Any], runner: Runner | None = None
               ) -> StudyResult:
    """The weight search: per candidate and controller kind, the nominal case i and ii
    peaks and the fraction of mismatch draws within the tolerance.

    ``synth_config`` is the base synthesis config and ``vary_key(config, key, value)``
    sets one dotted key of it; ``runner`` runs the designs (:class:`DesignRun` jobs;
    default here, one after another; a failed synthesis comes back as ``{"error": ...}``
    and its row says so).  A candidate is ``admissible``
    when its nominal case i peak is at most 1 um (the paper's "about 1 um") and case ii
    is within the tolerance, for both kinds.  The summary names the admissible
    candidate with the largest smaller-of-the-two fractions (``best``).
    """
    r = config.robust
    mm = dataclasses.replace(config, mismatch=dataclasses.replace(config.mismatch,
                                                                  draws=r.draws))
    tol = sim.loop.tolerance * 1e6
    candidates = robust_candidates(r)
    designs, heads = _robust_designs(r, synth_config, vary_key, candidates, mm, sim)
    rows, by_candidate = _robust_rows(heads, (runner or in_process())(designs))
    summary = _robust_summary(r, candidates, by_candidate, tol)
    return StudyResult("robust", rows, summary, {})
