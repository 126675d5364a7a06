"""One ``hystctl diagnose`` run: diagnose a data set, and package the result as data.

No file I/O: the CLI reads the files and writes the HDF5 tree, the figures and
the Markdown summary that :func:`result_tree` and :func:`markdown_summary` return.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from hystctl.diagnosis.engine import DiagnosisResult, DiagnosisSettings, diagnose
from hystctl.diagnosis.synthetic import SyntheticSpec
from hystctl.measurements import Experiment


@dataclass(frozen=True)
class DiagnoseConfig:
    """Config of ``hystctl diagnose`` / ``hystctl diagnose-synth``.

    Attributes
    ----------
    diagnose : DiagnosisSettings
        Selection thresholds, holdout patterns, quadrature.
    synthetic : SyntheticSpec
        What ``diagnose-synth`` generates.
    """

    diagnose: DiagnosisSettings = field(default_factory=DiagnosisSettings)
    synthetic: SyntheticSpec = field(default_factory=SyntheticSpec)


def run_diagnose(
    experiments: Sequence[Experiment],
    settings: DiagnosisSettings,
    progress: Callable[[int], None] | None = None,
) -> DiagnosisResult:
    """Diagnose ``experiments`` (see :func:`hystctl.diagnosis.engine.diagnose`)."""
    return diagnose(experiments, settings, progress)


def _fit_group(fit) -> dict:
    out = {
        "@attrs": {"cause": fit.cause, "fit_rmse": fit.fit_rmse,
                   "holdout_rmse": fit.holdout_rmse, "fit_rmse_M_A_per_m": fit.fit_rmse_M,
                   "holdout_rmse_M_A_per_m": fit.holdout_rmse_M, "nfev": fit.nfev,
                   "seconds": fit.seconds},
        "values": {"@attrs": dict(fit.values)},
        "residuals": {},
    }
    for name, (rm, rs) in fit.residuals.items():
        g = {"M": rm}
        if rs is not None:
            g["strain"] = rs
        out["residuals"][_key(name)] = g
    return out


def _key(name: str) -> str:
    return name.replace("/", "_")


def result_tree(result: DiagnosisResult) -> dict:
    """The HDF5 tree: summary attributes, base and extended fits, residuals, table."""
    table = [c.row() for c in result.candidates]
    tree: dict = {
        "@attrs": {"cause": result.cause, "evidence": result.evidence, "gain": result.gain,
                   "gain_channel": result.gain_channel, "regime": result.regime,
                   "noise_M_A_per_m": result.noise_M, "noise_rho_M": result.noise_rho_M,
                   "holdout": result.holdout, "holdout_reason": result.holdout_reason,
                   "training": result.training, "seconds": result.seconds},
        "base": _fit_group(result.base),
        "extended": _fit_group(result.extended),
        "candidates": {"table": table},
        "candidate_fits": {},
        "data": {},
    }
    for c in result.candidates:
        if c.fit is not None:
            tree["candidate_fits"][c.cause] = _fit_group(c.fit)
    for e in result.experiments:
        g = {"H": e.field, "M": e.magnetization}
        if e.time is not None:
            g["t"] = e.time
        if e.strain is not None:
            g["strain"] = e.strain
        g["@attrs"] = {"source": e.source, "material": e.material}
        tree["data"][_key(e.name)] = g
    return tree


def markdown_summary(result: DiagnosisResult) -> str:
    """A short Markdown report of the diagnosis."""
    lines = [
        "# Model discrepancy diagnosis",
        "",
        f"**Cause: `{result.cause}`**. {result.evidence}",
        "",
        f"Held out: {', '.join(result.holdout)} ({result.holdout_reason}).",
        f"Training: {', '.join(result.training)}.",
        "",
        "| model | fit RMSE | held-out RMSE | held-out RMSE of M [A/m] |",
        "| --- | --- | --- | --- |",
        f"| base (quasi-static HEM) | {result.base.fit_rmse:.3%} | "
        f"{result.base.holdout_rmse:.3%} | {result.base.holdout_rmse_M:.4g} |",
        f"| chosen ({result.cause}) | {result.extended.fit_rmse:.3%} | "
        f"{result.extended.holdout_rmse:.3%} | {result.extended.holdout_rmse_M:.4g} |",
        "",
        f"Gain on held-out data: {result.gain:.1%} (all channels; "
        f"{result.gain_channel:.1%} on the channel the extension changes).  RMSEs in "
        "fractions of each channel's range (M and, where measured, strain).",
        "",
        "| cause | status | fingerprint (base -> extended) | held-out RMSE | dBIC (n_eff) "
        "| reason |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    for c in result.candidates:
        fp = "" if c.fingerprint is None else f"{c.fingerprint:.1f}"
        if c.fingerprint_after is not None:
            fp += f" -> {c.fingerprint_after:.1f}"
        hr = "" if c.holdout_rmse is None else f"{c.holdout_rmse:.3%}"
        cr = "" if c.criterion is None else f"{c.criterion:+.0f}"
        lines.append(f"| {c.cause} | {c.status} | {fp} | {hr} | {cr} | {c.reason} |")
    lines.append("")
    return "\n".join(lines)


def finite(x: float | None) -> float | None:
    """None for NaN (JSON-friendly)."""
    return None if x is None or not np.isfinite(x) else float(x)
