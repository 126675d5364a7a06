"""Table cells of the reproduction report: numbers, percentages, pass / fail, and the
flags and columns of study rows as read back from HDF5 (where NaN stands for no value)."""

from __future__ import annotations

import json
import math
from typing import Any

from hystctl.experiments.verdicts import is_converged


def _f(value: Any, digits: int = 2) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "-"
    return f"{value:.{digits}f}"


def _fig(links: list[str]) -> str:
    return " ".join(f"[{'H-M, H-y' if name.endswith('-loops.png') else 'r, y, e'}]({name})"
                    for name in links) or "-"


def _ensemble_cell(ens: dict[str, Any], key: str) -> str:
    """'**median** min-max (n = N)' of one ensemble column, e.g. key ``max`` (the peak)."""
    st = ens.get(f"ensemble_{key}_error_um") or {}
    if not st:
        return "-"
    return (f"**{_f(st.get('median'))}** {_f(st.get('min'))}-{_f(st.get('max'))} "
            f"(n = {st.get('n', 0)})")


def _settled_cell(st: dict[str, Any] | None, key: str) -> str:
    if not st:
        return "-"
    value = _f(st.get(f"{key}_error_um"))
    return value if st.get("settled") else f"not settled ({value})"


def _settled_pass_cell(m: dict[str, Any], st: dict[str, Any] | None) -> str:
    if m.get("unstable"):
        return "UNSTABLE"
    if not st:
        return "-"
    if not st.get("settled"):
        return "- (not settled)"
    return "PASS" if st.get("meets_tolerance") else "FAIL"


def _unstable(r: dict[str, Any]) -> bool:
    """A row's unstable flag; a row read back from HDF5 holds NaN where it had no value
    (e.g. a run that failed), which is not "unstable" (NaN is truthy in Python)."""
    if "error" in r:
        return False
    v = r.get("unstable")
    return bool(v) and not (isinstance(v, float) and math.isnan(v))


def _row_convergence(r: dict[str, Any]) -> dict[str, Any] | None:
    """A study row's halved-step check in :func:`convergence_label`'s form (None if absent)."""
    if "halved_step_change" not in r:
        return None
    return {"relative_change": r.get("halved_step_change", math.nan),
            "measured": _flag(r.get("convergence_measured")),
            "threshold": r.get("convergence_threshold", 0.05),
            "roundoff_change": r.get("roundoff_change", math.nan),
            "probes": r.get("convergence_probes", 0)}


def _metric_cells(m: dict[str, Any]) -> str:
    """Peak, RMS and hold peak; an unstable run shows UNSTABLE, never a number; a row with
    an ensemble quotes the ensemble's median and range."""
    if m.get("unstable"):
        return "UNSTABLE | UNSTABLE | UNSTABLE"
    if _has_ensemble(m):
        return " | ".join(_ensemble_cell({f"ensemble_{k}_error_um": {
            "median": m.get(f"ensemble_{k}_median_um"), "min": m.get(f"ensemble_{k}_min_um"),
            "max": m.get(f"ensemble_{k}_max_um"), "n": int(m["ensemble_n"])}}, k)
            for k in ("max", "rms", "hold_max"))
    return (f"{_f(m.get('max_error_um'))} | {_f(m.get('rms_error_um'))} | "
            f"{_f(m.get('hold_max_error_um'))}")


def _pass_cell(m: dict[str, Any], conv: dict[str, Any] | None,
               ensemble: dict[str, Any] | None = None) -> str:
    """PASS / FAIL of one run; the ensemble's verdict where one ran; UNDETERMINED for a
    run that is not converged and has no (agreeing) ensemble."""
    if _unstable(m):
        return "UNSTABLE"
    if ensemble:
        st = ensemble["ensemble_max_error_um"]
        return (f"{str(ensemble.get('ensemble_verdict')).upper()} (ensemble: "
                f"{ensemble.get('ensemble_members_passing', 0)} of {st['n']} pass)")
    if _has_ensemble(m):  # a study row with its ensemble's columns
        n, ok = int(m["ensemble_n"]), int(m.get("ensemble_passing", 0))
        return f"{_row_verdict(m).upper()} (ensemble: {ok} of {n} pass)"
    if conv and conv.get("measured") and not is_converged(conv):
        return "UNDETERMINED (not converged, no ensemble)"
    return "PASS" if m.get("meets_tolerance") else "FAIL"


def _groups(summary: dict[str, Any]) -> list[dict[str, Any]]:
    """A study's ``groups`` (stored as JSON text among the HDF5 attributes)."""
    groups = summary.get("groups", [])
    return json.loads(groups) if isinstance(groups, str) else list(groups)


def _pct2(value: Any, digits: int = 2) -> str:
    """A fraction as a percentage (``53.41%``); '-' where it is not a number."""
    return f"{value:.{digits}%}" if isinstance(value, (int, float)) else "-"


def _pct(value: Any) -> str:
    """A fraction as a percentage; n/a where none was formed (None, stored as 'null')."""
    return "n/a" if value is None or value == "null" else f"{100 * float(value):.0f} %"


def _row_cells(r: dict[str, Any]) -> str:
    """Peak | settled | RMS | settled RMS | hold of a study row (ensemble where it ran)."""
    if _unstable(r):
        return " | ".join(["UNSTABLE"] * 5)
    peak, rms, hold = _metric_cells(r).split(" | ")
    settled_rms = (_settled_cell({"rms_error_um": r.get("settled_rms_error_um"),
                                  "settled": _flag(r.get("settled"))}, "rms")
                   if _row_settled(r) != "-" else "-")
    return f"{peak} | {_row_settled(r)} | {rms} | {settled_rms} | {hold}"


def _flag(v: Any) -> bool:
    """A boolean column of a row: True, or 1.0 as read back from HDF5 (NaN is not)."""
    return v is True or (isinstance(v, (int, float)) and v == 1.0)


def _has_ensemble(r: dict[str, Any]) -> bool:
    """A study row with ensemble columns (rows read back from HDF5 hold NaN where a row
    had no value, and NaN is truthy)."""
    n = r.get("ensemble_n")
    return isinstance(n, (int, float)) and math.isfinite(n) and n > 0


def _row_settled(r: dict[str, Any]) -> str:
    """The settled-peak cell of a study row ('-' where the settled run was not made)."""
    flag = r.get("settled")
    if flag is None or (isinstance(flag, float) and math.isnan(flag)):
        return "-"
    return _settled_cell({"max_error_um": r.get("settled_max_error_um"),
                          "settled": _flag(r.get("settled"))}, "max")


def _row_verdict(r: dict[str, Any]) -> str:
    """A study row's verdict; rows written before verdicts were stored: from the flags."""
    if r.get("verdict"):
        return str(r["verdict"])
    return "unstable" if _unstable(r) else "pass" if r.get("meets_tolerance") else "fail"


def _row_peak(r: dict[str, Any]) -> float:
    """A study row's peak for a summary line: the ensemble median where one ran."""
    return r.get("ensemble_max_median_um") if _has_ensemble(r) else r.get("max_error_um")


def _finite(value: Any) -> bool:
    """Whether a stored value is a finite number (None where it was not stored)."""
    return value is not None and math.isfinite(value)


def _figure(study: dict[str, Any], alt: str) -> str:
    """The markdown image of a study's first figure ('' where it has none)."""
    return f"![{alt}]({study['figures'][0]})" if study.get("figures") else ""


def _if_ensemble(rows: list[dict[str, Any]], note: str) -> str:
    """``note`` where any of the study rows quotes an ensemble, else ''."""
    return note if any(_has_ensemble(r) for r in rows) else ""


def _row_settled_pass(r: dict[str, Any]) -> str:
    """The settled pass / fail cell of a study row ('-' where the settled run was not made)."""
    if _row_settled(r) == "-":
        return "-"
    if not _flag(r.get("settled")):
        return "- (not settled)"
    return "PASS" if _flag(r.get("settled_meets_tolerance")) else "FAIL"
