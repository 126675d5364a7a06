"""The report's first table: each of the paper's claims beside ours, with the verdict.

One row per claim (Figure 7's inverse error; cases i, ii and iii for H2 and
H-infinity): the paper's number, ours, the run's own verdict as its result stores it,
whether that reproduces the paper (:func:`~hystctl.experiments.verdicts.paper_verdict`)
and whether the run is converged, with the cause where it is not
(:func:`~hystctl.experiments.verdicts.converged_flag`).  Every other run in the folder
(another model, structure, design or stroke; another inversion; a diagnosis) follows in
the same form, grouped by model and structure, each naming its model and its file;
then the physics warnings the runs stored, one line each.
"""

from __future__ import annotations

import math
from typing import Any

from hystctl.experiments.runs import PAPER_MODEL, PAPER_STROKE_HZ
from hystctl.experiments.simulate import PAPER_RESULTS
from hystctl.experiments.verdicts import KINDS, converged_flag, paper_verdict
from hystctl.simulation.closed_loop import CASES

HEADER = ["| claim | model | paper | ours | run's verdict | reproduces the paper? | converged "
          "| result |",
          "| --- | --- | --- | --- | --- | --- | --- | --- |"]

#: Figure 7 of the paper: Algorithm 1 with Delta-H = 2 A/m, relative error under 1 %.
PAPER_INVERSE = ("under 1 % of 4e5 A/m at Delta-H = 2 A/m (Fig. 7)", 2.0)

KIND_NAMES = {"h2": "H2", "hinf": "H-infinity"}


def _um(value: Any) -> str:
    return f"{value:.2f} um" if isinstance(value, (int, float)) and math.isfinite(value) \
        else "-"


def ours(sim: dict[str, Any], stroke: bool = True) -> str:
    """Our number for a run: the windowed milling peak (the ensemble's median where one
    ran), the settled peak beside it, and (``stroke``) the stroke where it is not the
    paper's."""
    m, ens, st = sim.get("metrics") or {}, sim.get("ensemble"), sim.get("settled") or {}
    if m.get("unstable"):
        return f"UNSTABLE (stopped at {m.get('stopped_at', math.nan):.3g} s)"
    if ens:
        e = ens.get("ensemble_max_error_um") or {}
        text = (f"median {_um(e.get('median'))} ({_um(e.get('min'))}-{_um(e.get('max'))}, "
                f"{e.get('n', 0)} members)")
    else:
        text = _um(m.get("max_error_um"))
    if st.get("settled"):
        text += f", settled {_um(st.get('max_error_um'))}"
    label = sim.get("label")
    if stroke and label is not None and math.isfinite(label.stroke_hz) and \
            label.stroke_hz != PAPER_STROKE_HZ:
        text += f" ({label.stroke_hz:g} Hz stroke; the paper's is {PAPER_STROKE_HZ:g} Hz)"
    return text


def _cell(text: str) -> str:
    """``text`` inside a Markdown table cell (its pipes escaped)."""
    return str(text).replace("|", "\\|")


def _file(path: str) -> str:
    return f"[{path}]({path})"


def claim_row(case: str, kind: str, sim: dict[str, Any] | None) -> str:
    """The row of one of the paper's six runs; the verdict columns are the result's."""
    paper, bound = PAPER_RESULTS[(case, kind)]
    claim = f"{case.replace('-', ' ')}, {KIND_NAMES[kind]}"
    if not sim:
        return f"| {claim} | {PAPER_MODEL} | {paper} | no result | - | no: missing | - | - |"
    if sim.get("error"):
        return (f"| {claim} | {PAPER_MODEL} | {paper} | not run: {_cell(sim['error'])} | - | "
                "no: not run | - | - |")
    reproduced = paper_verdict(case, sim.get("metrics"), None, bound, sim.get("ensemble"),
                               sim.get("settled"), sim.get("verdict"))
    label = sim.get("label")
    return (f"| {claim} | {PAPER_MODEL} | {paper} | {ours(sim)} | {sim.get('verdict') or '-'} "
            f"| {reproduced} | {_cell(converged_flag(sim.get('convergence')))} | "
            f"{_file(label.path) if label is not None else '-'} |")


def _beyond_run_row(sim: dict[str, Any]) -> str:
    label = sim["label"]
    paper, reproduced = "not in the paper", "-"
    if label.paper:  # one more run of a paper claim, under another name
        paper, bound = PAPER_RESULTS[(label.case, label.kind)]
        reproduced = paper_verdict(label.case, sim.get("metrics"), None, bound,
                                   sim.get("ensemble"), sim.get("settled"), sim.get("verdict"))
    return (f"| {label.setup} | {label.models} | {paper} | {ours(sim, stroke=False)} | "
            f"{sim.get('verdict') or '-'} | {reproduced} | "
            f"{_cell(converged_flag(sim.get('convergence')))} | {_file(label.path)} |")


def inverse_is_paper(inv: dict[str, Any]) -> bool:
    """An inversion of the paper's set (no model file)."""
    return not inv["attrs"].get("model_source") and inv.get("material") in (None, "terfenol-d")


def inverse_row(inv: dict[str, Any] | None, claim: str = "Fig. 7: inverse error d") -> str:
    """The Figure 7 row: Algorithm 1's largest |d| / 4e5 A/m against the paper's 1 %."""
    text, step = PAPER_INVERSE
    if inv is None:
        return f"| {claim} | {PAPER_MODEL} | {text} | no result | - | no: missing | - | - |"
    a, attrs = inv["algorithm1"], inv["attrs"]
    rel, dh = a.get("max_rel_error", math.nan), attrs.get("field_step_A_per_m", math.nan)
    verdict = attrs.get("verdict") or ("pass" if rel < 0.01 else "fail")
    model = f"`{attrs['model_source']}`" if attrs.get("model_source") else PAPER_MODEL
    if not inverse_is_paper(inv):
        text, reproduced = "not in the paper", "-"
    elif verdict != "pass":
        reproduced = "no: over the paper's 1 %"
    else:
        reproduced = "yes" if dh == step else f"partly: at Delta-H = {dh:g} A/m, not {step:g}"
    return (f"| {claim} | {model} | {text} | {100 * rel:.2f} % (Delta-H = {dh:g} A/m) | "
            f"{verdict} | {reproduced} | - (no step check) | {_file(inv['path'])} |")


def diagnosis_row(name: str, d: dict[str, Any]) -> str:
    """A diagnosis: the cause it named and its held-out gain."""
    base = (d.get("base") or {}).get("holdout_rmse")
    ext = (d.get("extended") or {}).get("holdout_rmse")
    gain = d.get("gain")
    rmse = (f", held-out RMSE {base:.2%} -> {ext:.2%}" if isinstance(base, (int, float))
            and isinstance(ext, (int, float)) else "")
    gain_text = f" (gain {gain:.0%})" if isinstance(gain, (int, float)) else ""
    cause = d.get("cause")
    verdict = "no cause named" if cause in (None, "none") else "cause named"
    source = d.get("source")
    return (f"| diagnosis of {name} | its own fit | not in the paper | cause `{cause}`{rmse}"
            f"{gain_text} | {verdict} | - | - | {_file(source) if source else '-'} |")


def warning_lines(runs: tuple[dict[str, Any], ...] | list[dict[str, Any]]) -> list[str]:
    """The physics warnings the runs stored, one line each, naming the run's file."""
    return [f"* `{r['label'].path}`: {w}" for r in runs for w in r.get("warnings") or []]


def answer_section(sims: dict[tuple[str, str], dict[str, Any]],
                   runs: tuple[dict[str, Any], ...] = (),
                   inverses: tuple[dict[str, Any], ...] = (),
                   diagnoses: dict[str, dict[str, Any]] | None = None) -> list[str]:
    """The first table (the paper's claims), the beyond-paper table and the warnings."""
    paper_inverses = sorted((i for i in inverses if inverse_is_paper(i)),
                            key=lambda i: (i["path"] != "invert.h5", i["path"]))
    first = paper_inverses[0] if paper_inverses else None
    out = ["## Does the paper reproduce?", "",
           "Each claim of the paper beside our run of it.  The run's verdict is the one its "
           "result file stores (pass / fail against 2 um on the windowed peak; the "
           "ensemble's where one ran; undetermined for a run that is not converged and has "
           "no ensemble); converged is the halved-step check with its round-off probes, "
           "and where it fails, the change that is over the threshold.", "", *HEADER,
           inverse_row(first)]
    out += [claim_row(case, kind, sims.get((case, kind))) for case in CASES for kind in KINDS]
    others = _other_runs(sims, runs)
    beyond = _beyond_rows(inverses, first, others, diagnoses)
    if beyond:
        out += ["", "Beyond the paper (every other result in the folder, grouped by model "
                "and structure; repetitive control, the 50 Hz stroke, other models, the "
                "diagnoses):", "", *HEADER, *beyond]
    warnings = warning_lines(list(sims.values()) + others)
    if warnings:
        out += ["", "Physics warnings the runs stored (the run is still reported; its "
                "numbers hold for the model as extrapolated):", "", *warnings]
    return out + [""]


def _other_runs(sims: dict[tuple[str, str], dict[str, Any]],
                runs: tuple[dict[str, Any], ...]) -> list[dict[str, Any]]:
    """The runs that are not the paper's chosen ones, by group, stroke, case, kind, file."""
    chosen = {id(s) for s in sims.values()}
    return sorted((r for r in runs if id(r) not in chosen),
                  key=lambda r: (r["label"].group, r["label"].stroke_hz, r["label"].case,
                                 r["label"].kind, r["label"].path))


def _beyond_rows(inverses: tuple[dict[str, Any], ...], first: dict[str, Any] | None,
                 others: list[dict[str, Any]],
                 diagnoses: dict[str, dict[str, Any]] | None) -> list[str]:
    """The beyond-paper table's rows: the other inverses, the other runs, the diagnoses."""
    return ([inverse_row(i, "inverse error d") for i in inverses if i is not first]
            + [_beyond_run_row(r) for r in others]
            + [diagnosis_row(name, d) for name, d in (diagnoses or {}).items()])
