"""The reproduction report (``hystctl report``): markdown from already-read results.

:func:`build_report` takes plain data (what the CLI read from ``results/``) and
returns the markdown text; it reads and writes nothing itself.  It assembles the
sections, each from its own module: the Section 4 runs (:mod:`.runs`), the 3000 rpm
structures (:mod:`.structures`), the studies (:mod:`.studies`), the diagnosis
(:mod:`.diagnosis`) and the choices the paper leaves open (:mod:`.choices`); their
table cells are formatted by :mod:`.cells`.
"""

from __future__ import annotations

from typing import Any

from hystctl.experiments.answer import answer_section
from hystctl.experiments.report.choices import _choices, config_notes
from hystctl.experiments.report.diagnosis import _diagnoses, _sweep
from hystctl.experiments.report.runs import _section4_rows, _settled_section
from hystctl.experiments.report.structures import (
    _feedforward_notes,
    _feedforward_rows,
    _two_dof_notes,
    repetitive_section,
)
from hystctl.experiments.report.studies import _robust, _studies
from hystctl.experiments.verdicts import (
    KINDS,
    convergence_cause,
    convergence_label,
    is_converged,
    paper_verdict,
)

#: The report's public names; the verdict helpers are re-exported for the CLI
#: (``hystctl report``) and for :mod:`hystctl.results.report`.
__all__ = [
    "KINDS",
    "build_report",
    "config_notes",
    "convergence_cause",
    "convergence_label",
    "is_converged",
    "paper_verdict",
    "repetitive_section",
]


def build_report(sims: dict[tuple[str, str], dict[str, Any]],
                 studies: dict[str, dict[str, Any]],
                 *, make_all_seconds: float | None, bench: dict[str, Any] | None,
                 config_notes: dict[str, Any],
                 diagnoses: dict[str, dict[str, Any]] | None = None,
                 sweep: dict[str, Any] | None = None,
                 feedforward: dict[tuple[str, str], dict[str, Any]] | None = None,
                 feedforward_studies: dict[str, dict[str, Any]] | None = None,
                 robust_mismatch: dict[str, dict[str, Any]] | None = None,
                 two_dof: dict[tuple[str, str], dict[str, Any]] | None = None,
                 two_dof_studies: dict[str, dict[str, Any]] | None = None,
                 repetitive: dict[str, Any] | None = None,
                 runs: tuple[dict[str, Any], ...] = (),
                 inverses: tuple[dict[str, Any], ...] = ()) -> str:
    """Markdown of the reproduction report: first the answer (the paper's claims beside
    ours, :func:`~hystctl.experiments.answer.answer_section`), then the details.

    Parameters
    ----------
    sims : dict
        (case, kind) -> {"metrics": {...}, "attrs": {...}, "figures": [names],
        "error": str or None}.
    studies : dict
        Study name -> {"rows": [dict], "summary": {...}, "figures": [names]}.
    make_all_seconds : float or None
        Elapsed time of ``make all`` up to the report [s].
    bench : dict or None
        ``results/bench.json`` if present.
    config_notes : dict
        The choices to state: control rate, bias, Delta-H, quadrature, scale factor.
    diagnoses : dict or None
        Data-set label -> the ``hystctl diagnose --json`` summary.
    sweep : dict or None
        The ``hystctl diagnose-sweep`` result
        (:func:`hystctl.results.sweep.read` of its file).
    feedforward, feedforward_studies : dict or None
        The 50 Hz runs (as ``sims``) and studies of the feedforward structure
        (``results/feedforward``, make milling-50hz).
    robust_mismatch : dict or None
        Controller kind -> the summary of the tuned design's mismatch study
        (``results/robust``, make robust).
    runs : tuple of dict
        Every simulation in the folder, each as in ``sims`` with its ``label``
        (:class:`~hystctl.experiments.runs.RunLabel`) and ``warnings``.
    inverses : tuple of dict
        Every ``hystctl invert`` result: ``path``, ``attrs``, ``algorithm1``,
        ``material``.
    """
    lines = ["# hystctl reproduction report: Smith & Nealis, Section 4", ""]
    lines += answer_section(sims, runs, inverses, diagnoses)
    if make_all_seconds is not None:
        lines += [f"`make all` had run for **{make_all_seconds:.0f} s** when this report was "
                  "written (the paper's runs, the quick studies and the generated-set "
                  "diagnosis; the long studies and the slow tests are `make studies`, "
                  "docs/make.md).", ""]
    lines += [
        "Milling-phase metrics are over the stroke after its first period; the tracking "
        "error is the true r - y (the 60 Hz sensor noise enters through the controller, not "
        "the metric).  Tolerance 2 um.", "",
        "## Section 4: six runs (and the 3000 rpm stroke)", "",
        "The halved-step column is the convergence check, measured for each run: "
        "the same run at twice the control rate; the relative change of the milling peak "
        "must stay under the threshold (5 %), and so must the spread of the peak over the "
        "round-off probes (the run and its halved-step run from initial states perturbed "
        "at 1e-12), where they ran.  A run over either is marked NOT CONVERGED, with the "
        "change that is over it: one "
        "run is then one sample of a marginal oscillation, not a result, so it is run as an "
        "ensemble (tone phase x initial-state round-off x the control rate and twice it) "
        "and its cells quote the ensemble: **median**, min-max and the member count n.  "
        "Its pass / fail is stated only when every member agrees; otherwise it is "
        "UNDETERMINED.  The settled columns are the periodic steady state (see below the "
        "table); the pass 2 um column stays on the windowed peak.", "",
        "| case | controller | design | peak [um] | settled peak [um] | RMS [um] | "
        "settled RMS [um] | hold peak [um] | halved-step change | paper | pass 2 um | "
        "pass 2 um, settled | reproduces the paper? | figures |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    rows, notes = _section4_rows(sims, studies)
    lines += (rows + _feedforward_rows(feedforward or {})
              + _feedforward_rows(two_dof or {}, "2dof"))
    lines.append("")
    lines += _feedforward_notes(feedforward or {}, feedforward_studies or {})
    lines += _two_dof_notes(two_dof or {}, two_dof_studies or {})
    lines += repetitive_section(repetitive, two_dof or {}, two_dof_studies or {},
                                feedforward_studies or {})
    lines += _settled_section(sims)
    if notes:
        lines += ["### Where the paper is not reproduced, and why", ""] + notes + [""]
    lines += _studies(studies)
    lines += _robust(studies.get("robust"), studies.get("mismatch"), robust_mismatch or {})
    lines += _diagnoses(diagnoses or {})
    lines += _sweep(sweep)
    lines += _choices(config_notes, bench)
    return "\n".join(lines).rstrip() + "\n"
