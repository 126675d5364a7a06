"""Figures of ``hystctl diagnose``: residuals and fingerprint plots (PNG; no physics here)."""

from __future__ import annotations

import textwrap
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


def _scale(arrays, unit: str = "A/m") -> tuple[float, str]:
    """(factor, unit) that keeps an axis's numbers short: kilo from 1e4, mega from 1e7."""
    peak = max((float(np.nanmax(np.abs(a))) for a in arrays
                if np.size(a) and np.any(np.isfinite(a))), default=0.0)
    for limit, factor, prefix in ((1e7, 1e-6, "M"), (1e4, 1e-3, "k")):
        if peak >= limit:
            return factor, prefix + unit
    return 1.0, unit


def _has_energy(result: DiagnosisResult) -> bool:
    ev = result.model_free
    return ev is not None and bool(ev.rate_groups)


def _energy_panel(ax, result: DiagnosisResult) -> None:
    """Energy per cycle against frequency: the data with their model-free 95 % intervals,
    the base and the extended model, one line per group of loops along one field path."""
    files = result.fingerprints["files"]
    ev = result.model_free
    groups = [[lp.name for lp in g.loops] for g in ev.rate_groups]
    loops = {lp.name: lp for lp in ev.loops}
    by_name = {e.name: file_label(e) for e in result.experiments}
    fy, uy = _scale([[loops[n].energy_per_cycle.upper for n in g] for g in groups], "J/m^3")
    for k, names in enumerate(groups):
        f = [loops[n].frequency for n in names]
        _energy_data(ax, k, f, [loops[n].energy_per_cycle for n in names], fy)
        _energy_models(ax, k, f, [files.get(by_name.get(n, ""), {}) for n in names], fy,
                       result.cause)
    ax.set_xscale("log")
    ax.legend(fontsize=7)
    ax.set_xlabel("drive frequency [Hz]")
    ax.set_ylabel(f"energy per cycle -mu0 oint M dH [{uy}]")
    ax.set_title("rate_dependence: loop energy vs frequency\n"
                 "(data: model-free 95 % intervals)")


def _energy_data(ax, k: int, f: list, w: list, fy: float) -> None:
    """Group ``k``'s measured energies per cycle ``w`` at frequencies ``f`` with their
    model-free 95 % intervals, scaled by ``fy``."""
    ax.errorbar(f, [x.value * fy for x in w],
                yerr=[[(x.value - x.lower) * fy for x in w],
                      [(x.upper - x.value) * fy for x in w]],
                fmt="o", capsize=3, color=f"C{k}", label="data (95 %)" if k == 0 else None)


def _energy_models(ax, k: int, f: list, d: list[dict], fy: float, cause: str | None) -> None:
    """Group ``k``'s base and extended model energies per cycle (from the per-file
    fingerprints ``d``) where every file of the group has them, scaled by ``fy``."""
    if all("energy_model" in x for x in d):
        ax.plot(f, [x["energy_model"] * fy for x in d], "s--", color=f"C{k}", alpha=0.6,
                label="base" if k == 0 else None)
    if all("energy_extended" in x for x in d):
        ax.plot(f, [x["energy_extended"] * fy for x in d], "^-", color=f"C{k}",
                label=f"extended ({cause})" if k == 0 else None)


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


def _rms(values: np.ndarray) -> float:
    return float(np.sqrt(np.mean(values ** 2)))


def _residuals_figure(result: DiagnosisResult, path: Path) -> Path:
    """Residuals of the base model vs time (or sample index, where a file has no time
    column), vs H, and their RMS per loop."""
    files = result.fingerprints["files"]
    timed = all("t" in d for d in files.values())
    fr, ur = _scale([d["residual_M"] for d in files.values()])
    fh, uh = _scale([d["H"] for d in files.values()])
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.6))
    offset = 0.0
    for name, d in files.items():
        x = (d["t"] if timed else np.arange(d["H"].size, dtype=float)) + offset
        axes[0].plot(x, d["residual_M"] * fr, lw=0.6, label=name)
        offset = float(x[-1]) + (0.0 if timed else 1.0)
        axes[1].plot(d["H"] * fh, d["residual_M"] * fr, lw=0.6)
    axes[0].set_xlabel("time, files one after another [s]" if timed
                       else "sample, files one after another [-]")
    axes[0].set_ylabel(f"M residual, data - base [{ur}]")
    axes[0].set_title("residual along the data", fontsize=9)
    axes[0].legend(fontsize=6)
    axes[1].set_xlabel(f"H [{uh}]")
    axes[1].set_ylabel(f"M residual, data - base [{ur}]")
    axes[1].set_title("residual against the field", fontsize=9)
    names = list(files)
    rms_b = [_rms(files[n]["residual_M"]) * fr for n in names]
    rms_e = [_rms(files[n].get("residual_M_extended", files[n]["residual_M"])) * fr
             for n in names]
    xs = np.arange(len(names))
    axes[2].bar(xs - 0.2, rms_b, 0.4, label="base")
    axes[2].bar(xs + 0.2, rms_e, 0.4, label=f"extended ({result.cause})")
    axes[2].set_xticks(xs, [n + (" (held out)" if n in result.holdout else "") for n in names],
                       rotation=60, fontsize=6, ha="right")
    axes[2].set_xlabel("data file")
    axes[2].set_ylabel(f"RMS M residual per file [{ur}]")
    axes[2].set_title("RMS residual per file, base vs extended", fontsize=9)
    axes[2].legend(fontsize=7)
    fig.suptitle(f"Residuals of the base model over every file; cause: {result.cause}")
    fig.tight_layout()
    save_png(fig, path, dpi=110)
    return path


def _rate_panel(ax, files: dict) -> None:
    fx, ux = _scale([d["dHdt"] for d in files.values() if "dHdt" in d], "A/(m s)")
    fy, uy = _scale([d["residual_M"] for d in files.values()])
    for name, d in files.items():
        if "dHdt" in d:
            ax.plot(d["dHdt"] * fx, d["residual_M"] * fy, ".", ms=1, label=name)
    ax.set_xlabel(f"dH/dt [{ux}]")
    ax.set_ylabel(f"M residual [{uy}]")
    ax.set_title("rate_dependence / sensor_delay:\nresidual vs dH/dt")


def _dwell_panel(ax, files: dict) -> None:
    fy, uy = _scale([d["residual_M"] for d in files.values() if "dwells" in d])
    for d in files.values():
        for i0, i1 in d.get("dwells", ()):
            tt = d["t"][i0:i1] - d["t"][i0] + (d["t"][i0] - d["t"][max(i0 - 1, 0)])
            ax.semilogx(tt, (d["residual_M"][i0:i1] - d["residual_M"][i0]) * fy, lw=0.8)
    ax.set_xlabel("time in dwell [s]")
    ax.set_ylabel(f"M residual drift [{uy}]")
    ax.set_title("thermal_relaxation: dwell drift vs log time")


def _xcorr_panel(ax, files: dict) -> None:
    for name, d in files.items():
        if "xcorr" in d:
            ax.plot(d["xcorr_lag_s"] * 1e3, d["xcorr"], lw=0.8, label=name)
    ax.axvline(0.0, color="k", lw=0.5)
    ax.set_xlabel("lag [ms]")
    ax.set_ylabel("corr(residual, dH/dt) [1]")
    ax.set_title("sensor_delay: residual-input cross-correlation")


def _strain_panel(ax, files: dict) -> None:
    fx, ux = _scale([d["M"] for d in files.values() if "M" in d])
    for d in files.values():
        if "strain_residual_at_M" in d:
            ax.plot(d["M"] * fx, d["strain_residual_at_M"] * 1e6, ".", ms=1)
    ax.set_xlabel(f"M [{ux}]")
    ax.set_ylabel("strain - lambda(M) [1e-6]")
    ax.set_title("quartic_magnetostriction: strain residual vs M")


def _structure_panel(ax, result: DiagnosisResult) -> None:
    """The binned static structure of the training residual, per branch."""
    st = result.fingerprints["static"]
    fx, ux = _scale([st["H"]])
    fy, uy = _scale([st["rising"], st["falling"]])
    ax.plot(st["H"] * fx, st["rising"] * fy, "o-", ms=3, label="rising branch")
    ax.plot(st["H"] * fx, st["falling"] * fy, "s-", ms=3, label="falling branch")
    ax.axhline(0.0, color="k", lw=0.5)
    ax.legend(fontsize=7)
    ax.set_xlabel(f"H [{ux}]")
    ax.set_ylabel(f"binned mean M residual [{uy}]")
    ax.set_title(f"lognormal_coercivity: static structure (z = {st['z']:.1f})")


def _offset_panel(ax, files: dict) -> None:
    names = list(files)
    means = [float(np.mean(files[n]["residual_M"])) for n in names]
    ax.bar(np.arange(len(names)), means)
    ax.axhline(0.0, color="k", lw=0.5)
    ax.set_xticks(np.arange(len(names)), names, rotation=60, fontsize=6, ha="right")
    ax.set_xlabel("data file")
    ax.set_ylabel("mean M residual per file [A/m]")
    ax.set_title("sensor_offset: mean residual per file")


def _statistic_panel(ax, result: DiagnosisResult) -> None:
    """The fingerprint statistic of each cause before and after its refit."""
    rows = [c for c in result.candidates if c.fingerprint is not None]
    labels = [c.cause + ("" if c.static_base == "parametric" else " (np)") for c in rows]
    ax.barh(labels, [c.fingerprint for c in rows], label="base")
    ax.barh(labels,
            [c.fingerprint_after if c.fingerprint_after is not None else np.nan for c in rows],
            height=0.4, label="extended")
    ax.set_xlabel("fingerprint statistic [1]")
    ax.set_ylabel("cause")
    ax.legend(fontsize=7)
    ax.set_title("fingerprints, base vs refitted extension")


def _verdict_panel(ax, result: DiagnosisResult, left_out: list[tuple[str, str]]) -> None:
    """Every cause's status, the choice and the panels the data leave out (grouped by
    the reason), as text."""
    ax.axis("off")
    also = [a.cause for a in result.also if a.accepted]
    lines = [f"{c.cause}{'' if c.static_base == 'parametric' else ' (np)'}: {c.status}"
             for c in result.candidates]
    lines += ["", f"chosen: {result.cause}"] + ([f"also: {', '.join(also)}"] if also else [])
    lines.append(f"static base: {result.static_base}")
    reasons: dict[str, list[str]] = {}
    for title, why in left_out:
        reasons.setdefault(why, []).append(title)
    if reasons:
        lines += ["", "not drawn, nothing to draw in these data:"]
    for why, titles in reasons.items():
        lines += textwrap.wrap(f"{', '.join(titles)}: {why}", 58, initial_indent="- ",
                               subsequent_indent="  ")
    ax.text(0.0, 1.0, "\n".join(lines), va="top", fontsize=7.5, family="monospace",
            transform=ax.transAxes)
    ax.set_title("verdict")


def _why(untestable: dict, causes: tuple[str, ...], otherwise: str) -> str:
    """Why a fingerprint panel is not drawn: its causes' untestable reason, else ours."""
    why = list(dict.fromkeys(untestable[c] for c in causes if c in untestable))
    return "; ".join(why) if why else otherwise


def fingerprint_panels(result: DiagnosisResult) -> tuple[list, list[tuple[str, str]]]:
    """The panels of the fingerprints figure that have something to draw, as
    (title, draw(ax)) pairs, and (title, why) for each one left out."""
    files = result.fingerprints["files"]
    untestable = result.fingerprints.get("untestable", {})
    has = {k: any(k in d for d in files.values())
           for k in ("dHdt", "dwells", "xcorr", "strain_residual_at_M")}
    specs = [
        ("residual vs dH/dt", has["dHdt"], lambda ax: _rate_panel(ax, files),
         _why(untestable, ("rate_dependence", "sensor_delay"), "no time column")),
        ("dwell drift", has["dwells"], lambda ax: _dwell_panel(ax, files),
         _why(untestable, ("thermal_relaxation",), "no dwell (a held field) in the data")),
        ("loop energy vs frequency", _has_energy(result),
         lambda ax: _energy_panel(ax, result),
         _why(untestable, ("rate_dependence",),
              "no loops along one field path at two or more frequencies")),
        ("residual-input cross-correlation", has["xcorr"], lambda ax: _xcorr_panel(ax, files),
         _why(untestable, ("sensor_delay",), "no time column")),
        ("strain residual vs M", has["strain_residual_at_M"],
         lambda ax: _strain_panel(ax, files),
         _why(untestable, ("quartic_magnetostriction",), "no strain column")),
        ("static structure", result.fingerprints.get("static") is not None,
         lambda ax: _structure_panel(ax, result),
         _why(untestable, ("lognormal_coercivity",), "too few samples per field bin")),
        ("mean residual per file", bool(files), lambda ax: _offset_panel(ax, files),
         "no files"),
        ("fingerprint statistics", any(c.fingerprint is not None for c in result.candidates),
         lambda ax: _statistic_panel(ax, result), "no fingerprint computed"),
    ]
    drawn = [(title, draw) for title, ok, draw, _ in specs if ok]
    left_out = [(title, why) for title, ok, _, why in specs if not ok]
    return drawn, left_out


def _fingerprints_figure(result: DiagnosisResult, path: Path) -> Path:
    """One panel per fingerprint the data allow, and the verdict; the fingerprints the
    data leave out are named in the verdict panel with the reason (no empty panels)."""
    drawn, left_out = fingerprint_panels(result)
    n = len(drawn) + 1
    cols = min(3, n)
    rows = -(-n // cols)
    fig, ax = plt.subplots(rows, cols, figsize=(5 * cols, 4 * rows), squeeze=False)
    ax = ax.ravel()
    for a, (_, draw) in zip(ax, drawn, strict=False):
        draw(a)
    _verdict_panel(ax[len(drawn)], result, left_out)
    for a in ax[n:]:
        fig.delaxes(a)
    fig.suptitle(f"Fingerprints of each catalogued cause in the base model's residual "
                 f"(all {len(result.fingerprints['files'])} files); cause: {result.cause}")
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
