"""Figures of ``hystctl diagnose``: residuals and fingerprint plots (PNG; no physics here)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from hystctl.diagnosis.engine import DiagnosisResult, file_label  # noqa: E402
from hystctl.figures import save_png  # noqa: E402
from hystctl.figures.static import plot_static_validation  # noqa: E402

#: File names of the figures in a diagnose output folder.
FIGURES = ("residuals.png", "fingerprints.png", "static.png")


def _energy_panel(ax, result: DiagnosisResult) -> None:
    """Energy per cycle against frequency: the data with their model-free 95 % intervals,
    the base and the extended model, one line per group of loops along one field path."""
    files = result.fingerprints["files"]
    ev = result.model_free
    groups = [[lp.name for lp in g.loops] for g in ev.rate_groups] if ev is not None else []
    loops = {lp.name: lp for lp in ev.loops} if ev is not None else {}
    by_name = {e.name: file_label(e) for e in result.experiments}
    for k, names in enumerate(groups):
        f = [loops[n].frequency for n in names]
        w = [loops[n].energy_per_cycle for n in names]
        ax.errorbar(f, [x.value for x in w],
                    yerr=[[x.value - x.lower for x in w], [x.upper - x.value for x in w]],
                    fmt="o", capsize=3, color=f"C{k}", label="data (95 %)" if k == 0 else None)
        d = [files.get(by_name.get(n, ""), {}) for n in names]
        if all("energy_model" in x for x in d):
            ax.plot(f, [x["energy_model"] for x in d], "s--", color=f"C{k}", alpha=0.6,
                    label="base" if k == 0 else None)
        if all("energy_extended" in x for x in d):
            ax.plot(f, [x["energy_extended"] for x in d], "^-", color=f"C{k}",
                    label=f"extended ({result.cause})" if k == 0 else None)
    if groups:
        ax.set_xscale("log")
        ax.legend(fontsize=7)
    else:
        ax.text(0.5, 0.5, "no loops along one field path at two or more frequencies",
                ha="center", va="center", transform=ax.transAxes, fontsize=8)
    ax.set_xlabel("drive frequency [Hz]")
    ax.set_ylabel("energy per cycle -mu0 oint M dH [J/m^3]")
    ax.set_title("rate_dependence: loop energy vs frequency (model-free intervals)")


def plot_diagnosis(result: DiagnosisResult, residuals: str | Path,
                   fingerprints: str | Path, static: str | Path | None = None) -> list[Path]:
    """Write the residuals figure (vs time, vs H, per loop) at ``residuals``, the
    fingerprints figure at ``fingerprints`` and, with ``static``, the static-base
    validation there (a note where the data do not allow one); return the paths."""
    paths = [_residuals_figure(result, Path(residuals)),
             _fingerprints_figure(result, Path(fingerprints))]
    if static is not None:
        paths.append(_static_figure(result, Path(static)))
    return paths


def _residuals_figure(result: DiagnosisResult, path: Path) -> Path:
    """Residuals of the base model vs time, vs H, and their RMS per loop."""
    files = result.fingerprints["files"]
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.2))
    offset = 0.0
    for name, d in files.items():
        x = d["t"] + offset if "t" in d else np.arange(d["H"].size) + offset
        axes[0].plot(x, d["residual_M"], lw=0.6, label=name)
        offset = float(x[-1]) if "t" in d else float(x[-1]) + 1
        axes[1].plot(d["H"], d["residual_M"], lw=0.6)
    axes[0].set_xlabel("time, files concatenated [s] (sample index without time)")
    axes[0].set_ylabel("M residual, data - base [A/m]")
    axes[0].legend(fontsize=6)
    axes[1].set_xlabel("H [A/m]")
    axes[1].set_ylabel("M residual [A/m]")
    names = list(files)
    rms_b = [float(np.sqrt(np.mean(files[n]["residual_M"] ** 2))) for n in names]
    rms_e = [float(np.sqrt(np.mean(files[n].get("residual_M_extended",
                                                  files[n]["residual_M"]) ** 2))) for n in names]
    xs = np.arange(len(names))
    axes[2].bar(xs - 0.2, rms_b, 0.4, label="base")
    axes[2].bar(xs + 0.2, rms_e, 0.4, label=f"extended ({result.cause})")
    axes[2].set_xticks(xs, [n + (" (held out)" if n in result.holdout else "") for n in names],
                       rotation=60, fontsize=6, ha="right")
    axes[2].set_ylabel("RMS M residual per loop [A/m]")
    axes[2].legend(fontsize=7)
    fig.suptitle(f"Residuals of the base model; cause: {result.cause}")
    fig.tight_layout()
    save_png(fig, path, dpi=110)
    return path


def _signal_panels(ax, files: dict) -> None:
    """Panels 0, 1, 3, 4: residual vs dH/dt, dwell drift, cross-correlation, strain at M."""
    for name, d in files.items():
        if "dHdt" in d:
            ax[0].plot(d["dHdt"], d["residual_M"], ".", ms=1, label=name)
        if "xcorr" in d:
            ax[3].plot(d["xcorr_lag_s"], d["xcorr"], lw=0.8, label=name)
        if "dwells" in d:
            for i0, i1 in d["dwells"]:
                tt = d["t"][i0:i1] - d["t"][i0] + (d["t"][i0] - d["t"][max(i0 - 1, 0)])
                ax[1].semilogx(tt, d["residual_M"][i0:i1] - d["residual_M"][i0], lw=0.8)
        if "strain_residual_at_M" in d:
            ax[4].plot(d["M"], d["strain_residual_at_M"], ".", ms=1)
    ax[0].set_xlabel("dH/dt [A/m/s]")
    ax[0].set_ylabel("M residual [A/m]")
    ax[0].set_title("rate_dependence / sensor_delay: residual vs dH/dt")
    ax[1].set_xlabel("time in dwell [s]")
    ax[1].set_ylabel("M residual drift [A/m]")
    ax[1].set_title("thermal_relaxation: dwell drift vs log time")
    ax[3].set_xlabel("lag [s]")
    ax[3].set_ylabel("corr(residual, dH/dt)")
    ax[3].set_title("sensor_delay: residual-input cross-correlation")
    ax[4].set_xlabel("M [A/m]")
    ax[4].set_ylabel("strain - lambda(M) [1]")
    ax[4].set_title("quartic_magnetostriction: strain residual vs M")


def _static_panels(ax, result: DiagnosisResult, names: list[str]) -> None:
    """Panels 5 and 6: the binned static structure and the mean residual per file."""
    files = result.fingerprints["files"]
    st = result.fingerprints.get("static")
    if st is not None:
        ax[5].plot(st["H"], st["rising"], "o-", ms=3, label="rising branch")
        ax[5].plot(st["H"], st["falling"], "s-", ms=3, label="falling branch")
        ax[5].axhline(0.0, color="k", lw=0.5)
        ax[5].legend(fontsize=7)
    ax[5].set_xlabel("H [A/m]")
    ax[5].set_ylabel("binned mean M residual [A/m]")
    ax[5].set_title("lognormal_coercivity: static structure"
                    + (f" (z = {st['z']:.1f})" if st is not None else ""))
    means = [float(np.mean(files[n]["residual_M"])) for n in names]
    ax[6].bar(np.arange(len(names)), means)
    ax[6].axhline(0.0, color="k", lw=0.5)
    ax[6].set_xticks(np.arange(len(names)), names, rotation=60, fontsize=6, ha="right")
    ax[6].set_ylabel("mean M residual per file [A/m]")
    ax[6].set_title("sensor_offset: mean residual")


def _verdict_panels(ax, result: DiagnosisResult) -> None:
    """Panels 7 and 8: fingerprints before and after each refit, and every status."""
    rows = [c for c in result.candidates if c.fingerprint is not None]
    labels = [c.cause + ("" if c.static_base == "parametric" else " (np)") for c in rows]
    ax[7].barh(labels, [c.fingerprint for c in rows], label="base")
    ax[7].barh(labels,
               [c.fingerprint_after if c.fingerprint_after is not None else np.nan for c in rows],
               height=0.4, label="extended")
    ax[7].set_xlabel("fingerprint statistic [1]")
    ax[7].legend(fontsize=7)
    ax[7].set_title("fingerprints, base vs refitted extension")
    ax[8].axis("off")
    also = [a.cause for a in result.also if a.accepted]
    ax[8].text(0.0, 1.0, "\n".join(f"{c.cause}{'' if c.static_base == 'parametric' else ' (np)'}"
                                   f": {c.status}" for c in result.candidates)
               + f"\n\nchosen: {result.cause}" + (f"\nalso: {', '.join(also)}" if also else "")
               + f"\nstatic base: {result.static_base}", va="top", fontsize=9,
               family="monospace", transform=ax[8].transAxes)


def _fingerprints_figure(result: DiagnosisResult, path: Path) -> Path:
    """One panel per fingerprint (a note where the data leave it untestable), and the verdict."""
    files = result.fingerprints["files"]
    fig, ax = plt.subplots(3, 3, figsize=(15, 12))
    ax = ax.ravel()
    _signal_panels(ax, files)
    _energy_panel(ax[2], result)
    _static_panels(ax, result, list(files))
    untestable = result.fingerprints.get("untestable", {})
    panel_cause = {0: ("rate_dependence", "sensor_delay"), 1: ("thermal_relaxation",),
                   2: ("rate_dependence",), 3: ("sensor_delay",),
                   4: ("quartic_magnetostriction",)}
    for i, causes in panel_cause.items():
        why = [f"{c}: {untestable[c]}" for c in causes if c in untestable]
        if why and len(why) == len(causes):
            ax[i].text(0.5, 0.5, "untestable here\n" + "\n".join(why), ha="center",
                       va="center", transform=ax[i].transAxes, fontsize=8, wrap=True)
    _verdict_panels(ax, result)
    fig.tight_layout()
    save_png(fig, path, dpi=110)
    return path


def _static_figure(result: DiagnosisResult, path: Path) -> Path:
    if result.static_validation is not None:
        return plot_static_validation(result.static_validation, path)
    fig, ax = plt.subplots(figsize=(6, 2))
    ax.axis("off")
    ax.text(0.5, 0.5, "no static-base validation:\n" + result.static_validation_note,
            ha="center", va="center", wrap=True, fontsize=8, transform=ax.transAxes)
    return save_png(fig, path, dpi=110)
