"""One ``hystctl diagnose`` run: diagnose a data set, and package the result as data.

No file I/O: the CLI reads the files and writes the figures, the Markdown summary
of :func:`markdown_summary` and the HDF5 result (:mod:`hystctl.results.diagnose`).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from hystctl.diagnosis.engine import (
    ON_NONPARAMETRIC,
    DiagnosisResult,
    DiagnosisSettings,
    diagnose,
)
from hystctl.diagnosis.sweep import dataset, sweep_row
from hystctl.diagnosis.synthetic import SyntheticDataset, SyntheticSpec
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

    Examples
    --------
    >>> from hystctl import DiagnoseConfig
    >>> config = DiagnoseConfig()
    >>> config.diagnose.quadrature_points, config.diagnose.causes[:2]
    (64, ['rate_dependence', 'thermal_relaxation'])
    """

    diagnose: DiagnosisSettings = field(default_factory=DiagnosisSettings)
    synthetic: SyntheticSpec = field(default_factory=SyntheticSpec)


def run_diagnose(
    experiments: Sequence[Experiment],
    settings: DiagnosisSettings,
    progress: Callable[[int], None] | None = None,
) -> DiagnosisResult:
    """Diagnose ``experiments`` (see :func:`hystctl.diagnosis.engine.diagnose`).

    What ``hystctl diagnose`` computes: fit the base model, collect the model-free
    evidence, test each catalogued cause on held-out files and name the primary
    cause (or ``none``).

    Parameters
    ----------
    experiments : sequence of Experiment
        One material under several drive conditions (two or more files; measured
        ones from :func:`hystctl.io.data.read_dataset`).
    settings : DiagnosisSettings
        Causes, holdout patterns, thresholds and the quadrature (config section
        ``diagnose``).
    progress : callable, optional
        Called with 1 after each fit (a progress bar).

    Returns
    -------
    DiagnosisResult
        ``cause``, the evidence, every candidate's verdict, the base and the
        extended fits.

    Examples
    --------
    A generated set with a hidden sensor offset, diagnosed with that one cause
    listed and 16 x 16 relays to keep it quick:

    >>> from dataclasses import replace
    >>> from hystctl import DiagnoseConfig, run_diagnose, synthetic_dataset
    >>> config = DiagnoseConfig()
    >>> data = synthetic_dataset(replace(config.synthetic, effect="sensor_offset", seed=1))
    >>> settings = replace(config.diagnose, quadrature_points=16, causes=["sensor_offset"])
    >>> result = run_diagnose(data.experiments, settings)
    >>> result.cause
    'sensor_offset'
    """
    return diagnose(experiments, settings, progress)


def synthetic_dataset(spec: SyntheticSpec, generator: str = "hem") -> SyntheticDataset:
    """The data set of ``hystctl diagnose-synth``: 7 files with one hidden effect.

    Parameters
    ----------
    spec : SyntheticSpec
        The effect, seed and noise (config section ``synthetic``).
    generator : str
        ``hem`` (the model ``diagnose`` fits), ``ja`` (Jiles-Atherton) or ``bw``
        (Bouc-Wen) [-].

    Returns
    -------
    SyntheticDataset
        ``experiments`` (the files), the hidden ``effect`` and its ``strength``.

    Examples
    --------
    >>> from dataclasses import replace
    >>> from hystctl import DiagnoseConfig, synthetic_dataset
    >>> spec = replace(DiagnoseConfig().synthetic, effect="rate_dependence", seed=3)
    >>> data = synthetic_dataset(spec)
    >>> data.effect, [e.name for e in data.experiments][:3]
    ('rate_dependence', ['major_1Hz', 'major_4Hz', 'major_16Hz'])
    """
    return dataset(generator, spec)


def diagnose_summary(config: DiagnoseConfig, generator: str = "hem",
                     experiments: Sequence[Experiment] | None = None) -> dict:
    """One diagnosis as plain data (a run of ``hystctl sweep diagnose``).

    ``experiments`` are the measured files; None diagnoses the set ``config.synthetic``
    generates (``generator``: one of :data:`hystctl.diagnosis.sweep.GENERATORS`), and
    the summary also says what was hidden (``hidden_effect``), whether the named cause
    is right (``correct``, ``confusion``) and carries the diagnosis sweep's row
    (``sweep_row``).
    """
    t0 = time.perf_counter()
    spec = None
    if experiments is None:
        spec = config.synthetic
        experiments = dataset(generator, spec).experiments
    result = diagnose(experiments, config.diagnose)
    out = {**result.summary(), "generator": generator if spec is not None else "measured",
           "extended_holdout_rmse": result.extended.holdout_rmse,
           "base_holdout_rmse": result.base.holdout_rmse}
    if spec is not None:
        row = sweep_row(generator, spec, result, time.perf_counter() - t0)
        out.update({"hidden_effect": spec.effect, "correct": row["correct"],
                    "confusion": row["confusion"], "sweep_row": row})
    return out


def progress_total(settings: DiagnosisSettings) -> int:
    """Fits a diagnosis may report to its progress bar: the base, every candidate and the
    candidates tested again on the nonparametric static base [-]."""
    return 1 + len(settings.causes) + len(ON_NONPARAMETRIC)


def markdown_summary(result: DiagnosisResult) -> str:
    """A short Markdown report of the diagnosis."""
    lines = [
        "# Model discrepancy diagnosis",
        "",
        f"**Cause: `{result.cause}`**"
        + (f" (also: {', '.join(f'`{a.cause}`' for a in result.also if a.accepted)})"
           if any(a.accepted for a in result.also) else "")
        + f". {result.evidence}",
        "",
        f"Static base: {result.static_base}.",
        "",
        *rule_lines(result),
        *evidence_lines(result),
        *static_lines(result),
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
        f"Gain on held-out data: {result.gain:.1%} over every file, each held out in turn "
        f"({result.gain_channel:.1%} for the primary cause on the channel it changes); "
        f"{result.gain_split:.1%} on the held-out files above, all channels.  RMSEs in "
        "fractions of each channel's range (M and, where measured, strain).",
        "",
        "| cause | static base | status | fingerprint (base -> extended) | held-out RMSE "
        "| dBIC (n_eff) | reason |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for c in result.candidates:
        fp = "" if c.fingerprint is None else f"{c.fingerprint:.1f}"
        if c.fingerprint_after is not None:
            fp += f" -> {c.fingerprint_after:.1f}"
        hr = "" if c.holdout_rmse is None else f"{c.holdout_rmse:.3%}"
        cr = "" if c.criterion is None else f"{c.criterion:+.0f}"
        lines.append(f"| {c.cause} | {c.static_base} | {c.status} | {fp} | {hr} | {cr} "
                     f"| {c.reason} |")
    lines.append("")
    return "\n".join(lines)


def rule_lines(result: DiagnosisResult) -> list[str]:
    """Every candidate against the decision rule, and each one's gain file by file."""
    rows = result.verdicts()
    out = ["## Every candidate against the decision rule", "",
           "Each model is refitted without each file in turn and predicts it; the gain is "
           "the held-out RMSE reduction over every file against the model it extends, its "
           "interval a block bootstrap.  A candidate clears the rule with a gain of at "
           f"least {result.settings.min_gain:.0%} whose lower bootstrap quantile (5 %, "
           "three times smaller for each piece of contrary evidence, three times larger "
           "where the model-free evidence hints the cause) is above zero, also without "
           "the one file the gain rests on most.  A dynamic loss or a delay must also "
           "clear, over the loops of a field path driven at several rates, against its "
           "negative control: the same model with each of them driven at the other rates "
           "instead of its own.  Beside it, the improvement's size in "
           "noise sigmas on its best file (reported, not part of the rule).", "",
           "| cause | static base | against | held-out gain (90 % interval) | quantile "
           "tested | size (noise sigmas) | contrary evidence | why |",
           "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    for r in rows:
        gain = ("-" if r["gain"] is None else
                f"{r['gain']:+.1%} ({r['interval'][0]:+.1%} to {r['interval'][1]:+.1%})")
        tested = "-" if r["bound"] is None else f"{r['level']:.2g}: {r['bound']:+.1%}"
        size = "-" if r.get("effect_sigmas") is None else f"{r['effect_sigmas']:.2f}"
        out.append(f"| {r['cause']} | {r['static_base']} | {r['against'] or '-'} | {gain} "
                   f"| {tested} | {size} | {', '.join(r['contrary']) or '-'} | {r['why']} |")
    judged = [r for r in rows if r["per_file"]]
    if judged:
        files = list(judged[0]["per_file"])
        out += ["", "Held-out gain file by file (each file predicted by the model refitted "
                "without it):", "",
                "| cause | static base | " + " | ".join(files) + " |",
                "| --- | --- |" + " --- |" * len(files)]
        out += [f"| {r['cause']} | {r['static_base']} | "
                + " | ".join(f"{r['per_file'].get(f, float('nan')):+.1%}" for f in files) + " |"
                for r in judged]
    return [*out, ""]


def _interval(e: dict | None, scale: float = 1.0, digits: int = 4) -> str:
    if not e:
        return "-"
    return (f"{e['value'] * scale:.{digits}g} [{e['lower'] * scale:.{digits}g}, "
            f"{e['upper'] * scale:.{digits}g}]")


def evidence_lines(result: DiagnosisResult) -> list[str]:
    """The model-free evidence as Markdown: loops per rate group, loss separation, lag."""
    ev = result.summary()["model_free_evidence"]
    if "loops" not in ev:
        return [f"Model-free evidence: {ev.get('note', 'none')}.", ""]
    out = ["## Model-free evidence", "",
           f"Hinted (score > {ev['hint_threshold']:g}): "
           + (", ".join(f"`{c}`" for c in ev["hinted"]) or "nothing")
           + "; scores " + ", ".join(f"{k} {v:.1f}" for k, v in ev["scores"].items()) + ".",
           ""]
    loops = {lp["name"]: lp for lp in ev["loops"]}
    for g in ev["rate_groups"]:
        out += ["| loop | f [Hz] | energy per cycle [J/m^3] (95 %) | coercive field [A/m] |",
                "| --- | --- | --- | --- |"]
        for name in g["loops"]:
            lp = loops[name]
            out.append(f"| {name} | {lp['frequency_Hz']:g} | "
                       f"{_interval(lp['energy_per_cycle_J_per_m3'])} | "
                       f"{_interval(lp['coercive_field_A_per_m'])} |")
        sep = g["loss_separation"]
        out += ["", f"Growth {g['relative_growth']:+.1%} (z = {g['growth_z']:.1f}); lag test: "
                f"{g['lag']['preferred']} (log evidence dynamic vs delay "
                f"{g['lag']['log_evidence']:+.1f})"
                + ("" if sep is None else
                   f"; Bertotti separation W_hyst {_interval(sep['hysteresis_J_per_m3'])}, "
                   f"W_cl {_interval(sep['classical_J_per_m3_Hz'])} per Hz, "
                   f"W_exc {_interval(sep['excess_J_per_m3_Hz_half'])} per Hz^0.5")
                + ".", ""]
    ray = ev.get("rayleigh")
    if ray:
        out += [f"Amplitude law over {len(ray['amplitudes_A_per_m'])} loops: W ~ H_max^n with "
                f"n = {_interval(ray['loss_exponent'], digits=3)} (3 in the Rayleigh region); "
                f"nu {_interval(ray['rayleigh_constant_m_per_A'], digits=3)} m/A from the "
                f"susceptibility, {_interval(ray['loss_constant_m_per_A'], digits=3)} from the "
                f"loss: {'a' if ray['rayleigh_region'] else 'not a'} Rayleigh region.", ""]
    if ev["holds"]:
        out += [f"Holds: {len(ev['holds'])}, drift slopes "
                + ", ".join(_interval(h["slope_A_per_m_per_efold"], digits=3)
                            for h in ev["holds"]) + " A/m per e-fold of time.", ""]
    return out


def static_lines(result: DiagnosisResult) -> list[str]:
    """The static-base validation as Markdown: leave-one-loop-out errors of both bases."""
    v = result.static_validation
    if v is None:
        return [f"Static-base validation: {result.static_validation_note}.", ""]
    out = ["## Static base: parametric HEM against the nonparametric density", "",
           f"{v.selection}.  RMSE of M in % of each loop's own range; held out: fitted "
           "on the other loops.", "",
           "| loop | amplitude [A/m] | held out | parametric fit | nonparametric fit "
           "| parametric held-out | nonparametric held-out |",
           "| --- | --- | --- | --- | --- | --- | --- |"]
    for r in v.loops:
        out.append(f"| {r.name} | {r.amplitude:.4g} | "
                   f"{'inside' if r.inside else 'extrapolated'} | {r.parametric_fit:.2f} | "
                   f"{r.nonparametric_fit:.2f} | {r.parametric_heldout:.2f} | "
                   f"{r.nonparametric_heldout:.2f} |")
    out += ["", f"Better static base on the loops inside the fitted range: {v.better_base}.",
            ""]
    return out


def finite(x: float | None) -> float | None:
    """None for NaN (JSON-friendly)."""
    return None if x is None or not np.isfinite(x) else float(x)
