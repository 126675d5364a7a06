"""Figures of a milling simulation, in the style of the paper's Section 4.

* :func:`tracking_figure`: (a) reference r and position y, (b) error e = r - y
  [um] with the 2 um tolerance band (Figures 15, 16, 19, 20, 21, 23);
* :func:`loops_figure`: (a) the H-M and (b) the H-y relations met during the
  run (Figure 17).

These functions only draw the series of a result; they compute no physics.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from hystctl.figures import save_png  # noqa: E402
from hystctl.names import KINDS  # noqa: E402
from hystctl.simulation.closed_loop import ClosedLoopResult, TrackingTrace  # noqa: E402
from hystctl.simulation.reference import ReferenceTrajectory  # noqa: E402


def _finish(fig, ax, title: str, path: Path) -> Path:
    """Legend, title, layout; write the PNG and close the figure."""
    ax.legend(fontsize=8)
    ax.set_title(title, fontsize=10)
    fig.tight_layout()
    save_png(fig, path, dpi=110)
    return path


def metric_window(result: ClosedLoopResult, reference: ReferenceTrajectory
                  ) -> tuple[float, float]:
    """Where ``result``'s milling metrics were measured [s]: from the end of the first
    stroke period (a repetitive part: its judged periods) to the run's end."""
    start = (result.learning.judged_from if result.learning is not None
             else reference.metrics_start)
    return float(start), float(min(reference.end_time, result.metrics.stopped_at))


def window_text(window: tuple[float, float]) -> str:
    """``t = 2-4 s``: a metric's window [s] as the titles give it."""
    return f"t = {window[0]:.3g}-{window[1]:.3g} s"


def tracking_title(result: ClosedLoopResult | TrackingTrace,
                   window: tuple[float, float] | None) -> str:
    """What the error panel measures: the milling peak and RMS and their window."""
    if not isinstance(result, TrackingTrace):
        result = TrackingTrace.of(result, points=2)
    if result.unstable:
        return "UNSTABLE (stopped early): no milling peak"
    where = f" over {window_text(window)} (shaded)" if window is not None else ""
    return (f"milling peak |r - y| {result.max_error_um:.2f} um, "
            f"RMS {result.rms_error_um:.2f} um{where}")


def tracking_figure(result: ClosedLoopResult | TrackingTrace, path: str | Path,
                    title: str, window: tuple[float, float] | None = None) -> Path:
    """Reference vs position and the tracking error; PNG at ``path``.

    ``window`` [s] is where the milling peak and RMS are measured (the milling phase
    after its first period, or a repetitive part's judged periods): shaded in both
    panels and named in the error panel's title, with the labelled tolerance band.
    """
    path = Path(path)
    if not isinstance(result, TrackingTrace):
        result = TrackingTrace.of(result)
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    ax1.plot(result.t, result.r * 1e6, "k--", lw=1.0, label="reference r")
    ax1.plot(result.t, result.y * 1e6, "C0", lw=0.8, label="position y")
    ax1.set_ylabel("position [um]")
    ax1.set_title(title, fontsize=10)
    ax2.plot(result.t, result.e * 1e6, "C3", lw=0.6, label="error r - y")
    tol = result.tolerance_um
    ax2.axhspan(-tol, tol, color="0.5", alpha=0.12, lw=0,
                label=f"tolerance band +-{tol:g} um")
    for sign in (1, -1):
        ax2.axhline(sign * tol, color="0.5", ls=":", lw=0.8)
    if window is not None:
        for ax in (ax1, ax2):
            ax.axvspan(*window, color="C2", alpha=0.08, lw=0,
                       label=f"metric window {window_text(window)}")
    if np.any(np.isfinite(result.e)):
        lim = max(3 * tol, min(float(np.nanmax(np.abs(result.e))) * 1e6 * 1.1, 50 * tol))
        ax2.set_ylim(-lim, lim)
    ax1.legend(loc="upper left", fontsize=8)
    ax2.legend(loc="lower left", fontsize=7, ncol=3)
    ax2.set_ylabel("error e = r - y [um]")
    ax2.set_xlabel("time [s]")
    ax2.set_title(tracking_title(result, window), fontsize=9)
    fig.tight_layout()
    save_png(fig, path, dpi=110)
    return path


def loops_figure(result: ClosedLoopResult, path: str | Path, title: str) -> Path:
    """H-M and H-y relations of the run (Figure 17); PNG at ``path``."""
    path = Path(path)
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 4))
    h = result.H
    ok = np.isfinite(h)
    if np.any(ok):
        ax1.plot(h[ok] * 1e-3, result.M[ok] * 1e-3, "C0", lw=0.6)
        ax2.plot(h[ok] * 1e-3, result.y[ok] * 1e6, "C1", lw=0.6)
        ax1.set_xlabel("coil field H [kA/m]")
        ax2.set_xlabel("coil field H [kA/m]")
    else:
        ax1.plot(result.u * 1e-3, result.M * 1e-3, "C0", lw=0.6)
        ax2.plot(result.u * 1e-3, result.y * 1e6, "C1", lw=0.6)
        ax1.set_xlabel("u [kA/m] (case i: no field)")
        ax2.set_xlabel("u [kA/m] (case i: no field)")
    ax1.set_ylabel("magnetization M [kA/m]")
    ax2.set_ylabel("displacement y [um]")
    ax1.set_title("(a) H-M", fontsize=9)
    ax2.set_title("(b) H-y", fontsize=9)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    save_png(fig, path, dpi=110)
    return path


def learning_figure(result: ClosedLoopResult, path: str | Path, title: str) -> Path:
    """The repetitive part's learning transient: the peak |r - y| of every stroke period
    against the period index, the tolerance band and the judged periods shaded."""
    path = Path(path)
    learning = result.learning
    peaks = learning.period_max_error_um
    k = np.arange(1, peaks.size + 1)
    tol = result.metrics.tolerance_um
    fig, ax = plt.subplots(figsize=(8, 3.6))
    ax.semilogy(k, peaks, "o-", ms=3, lw=0.8, color="C0", label="peak |r - y| per period")
    ax.axhline(tol, color="C3", lw=0.8, ls="--", label=f"tolerance {tol:g} um")
    first = learning.judge_after_periods + 1
    ax.axvspan(first - 0.5, peaks.size + 0.5, color="C2", alpha=0.12,
               label=f"judged: periods {first}-{peaks.size}")
    if learning.periods_to_settle is not None:
        ax.axvline(learning.periods_to_settle, color="C2", lw=0.8,
                   label=f"within {tol:g} um from period {learning.periods_to_settle}")
    ax.set_xlabel("milling period index [-]")
    ax.set_ylabel("peak tracking error [um]")
    ax.legend(fontsize=7, loc="upper right")
    ax.grid(alpha=0.3, which="both")
    return _finish(fig, ax, f"{title}: judged peak {result.metrics.max_error_um:.2f} um "
                   f"(periods {first}-{peaks.size})", path)


def mismatch_figure(rows: list[dict], tolerance_um: float, nominal_um: float,
                    path: str | Path, title: str) -> Path:
    """Histogram of the Monte Carlo peak errors with the tolerance and the nominal run."""
    path = Path(path)
    peaks = np.array([r["max_error_um"] for r in rows], dtype=float)
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.hist(peaks[np.isfinite(peaks)], bins=15, color="C0", alpha=0.8)
    ax.axvline(tolerance_um, color="C3", ls="--", label=f"tolerance {tolerance_um:g} um")
    ax.axvline(nominal_um, color="k", ls=":", label=f"no mismatch {nominal_um:.2f} um")
    ax.set_xlabel("peak milling error [um]")
    ax.set_ylabel("mismatch draws [-]")
    return _finish(fig, ax, title, path)


def delta_h_figure(rows: list[dict], path: str | Path, title: str) -> Path:
    """Peak error and forward evaluations per sample against Delta-H (exact inverse dashed).

    The evaluation count is the deterministic cost; wall-clock times are in the table.
    """
    path = Path(path)
    alg = [r for r in rows if r["inverse"] == "algorithm1"]
    exact = [r for r in rows if r["inverse"] == "exact"]
    steps = np.array([r["field_step_A_per_m"] for r in alg])
    fig, ax1 = plt.subplots(figsize=(6.5, 4))
    ax1.semilogx(steps, [r["max_error_um"] for r in alg], "o-C0", label="peak error")
    ax1.set_xlabel("Delta-H [A/m]")
    ax1.set_ylabel("peak milling error [um]", color="C0")
    ax2 = ax1.twinx()
    ax2.loglog(steps, [r["evaluations_per_sample"] for r in alg], "s-C1", label="cost")
    ax2.set_ylabel("forward evaluations per sample [-]", color="C1")
    for r in exact:
        ax1.axhline(r["max_error_um"], color="C0", ls="--", lw=0.8)
        ax2.axhline(r["evaluations_per_sample"], color="C1", ls="--", lw=0.8)
    ax1.set_title(title + " (dashed: exact inverse)", fontsize=10)
    fig.tight_layout()
    save_png(fig, path, dpi=110)
    return path


def bias_figure(rows: list[dict], tolerance_um: float, path: str | Path, title: str) -> Path:
    """Peak milling error against the bias field H_0, one line per case."""
    path = Path(path)
    fig, ax = plt.subplots(figsize=(6, 4))
    for i, case in enumerate(sorted({r["case"] for r in rows})):
        sel = [r for r in rows if r["case"] == case and "max_error_um" in r]
        ax.plot([r["bias_field_A_per_m"] * 1e-3 for r in sel],
                [r["max_error_um"] for r in sel], "o-", color=f"C{i}", label=case)
    ax.axhline(tolerance_um, color="C3", ls="--", lw=0.8)
    ax.set_xlabel("bias field H_0 [kA/m]")
    ax.set_ylabel("peak milling error [um]")
    return _finish(fig, ax, title, path)


def stroke_figure(rows: list[dict], tolerance_um: float, path: str | Path,
                  title: str) -> Path:
    """Peak milling error per case and controller, one bar per stroke reading."""
    path = Path(path)
    readings = list(dict.fromkeys(r["reading"] for r in rows))
    labels = list(dict.fromkeys(f"{r['case']}\n{r['controller']}" for r in rows))
    width = 0.8 / max(len(readings), 1)
    fig, ax = plt.subplots(figsize=(7.5, 4))
    x = np.arange(len(labels))
    for i, reading in enumerate(readings):
        peaks = {f"{r['case']}\n{r['controller']}": r.get("max_error_um", np.nan)
                 for r in rows if r["reading"] == reading}
        ax.bar(x + (i - (len(readings) - 1) / 2) * width, [peaks.get(k, np.nan) for k in labels],
               width, color=f"C{i}", label=reading)
    ax.axhline(tolerance_um, color="C3", ls="--", lw=0.8, label=f"tolerance {tolerance_um:g} um")
    ax.set_xticks(x, labels, fontsize=8)
    ax.set_xlabel("case and controller")
    ax.set_ylabel("peak milling error [um]")
    return _finish(fig, ax, title, path)


def scale_factor_figure(rows: list[dict], tolerance_um: float, path: str | Path,
                        title: str) -> Path:
    """Peak milling error against the scale-factor multiplier, one line per controller."""
    path = Path(path)
    fig, ax = plt.subplots(figsize=(6, 4))
    for i, kind in enumerate(dict.fromkeys(r["controller"] for r in rows)):
        sel = [r for r in rows if r["controller"] == kind and "max_error_um" in r]
        ax.plot([r["factor"] for r in sel], [r["max_error_um"] for r in sel], "o-",
                color=f"C{i}", label=kind)
    ax.axhline(tolerance_um, color="C3", ls="--", lw=0.8, label=f"tolerance {tolerance_um:g} um")
    ax.set_xlabel("kappa / nominal kappa (chord slope) [1]")
    ax.set_ylabel("peak milling error [um]")
    return _finish(fig, ax, title, path)


def discrepancy_figure(groups: list[dict], tolerance_um: float, path: str | Path,
                       title: str) -> Path:
    """Peak milling error three ways per (stroke frequency, case, controller) group.

    One panel per stroke frequency (the 50 Hz peaks are an order above the 1 Hz ones):
    bars for the extended rod with the base inverse (trusting the base model), with
    its own inverse (after the extension), and the base model as both (promised).
    """
    path = Path(path)
    freqs = list(dict.fromkeys(g["stroke_frequency_hz"] for g in groups)) or [1.0]
    fig, axes = plt.subplots(1, len(freqs), figsize=(6 * len(freqs), 4), squeeze=False)
    ways = (("trusting_max_error_um", "extended rod, base inverse"),
            ("after_max_error_um", "extended rod and inverse"),
            ("promised_max_error_um", "base rod and inverse"))
    for ax, freq in zip(axes[0], freqs, strict=True):
        sel = [g for g in groups if g["stroke_frequency_hz"] == freq]
        x = np.arange(len(sel))
        for i, (key, label) in enumerate(ways):
            ax.bar(x + (i - 1) * 0.27, [g[key] for g in sel], 0.27, color=f"C{i}", label=label)
        ax.set_xticks(x, [f"{g['case']}\n{g['controller']}" for g in sel], fontsize=8)
        ax.set_xlabel("case and controller")
        ax.axhline(tolerance_um, color="C3", ls="--", lw=0.8,
                   label=f"tolerance {tolerance_um:g} um")
        ax.set_ylabel("peak milling error [um]")
        ax.set_title(f"{freq:g} Hz stroke", fontsize=9)
        ax.legend(fontsize=7)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    save_png(fig, path, dpi=110)
    return path


def round_trip_figure(groups: list[dict], path: str | Path, title: str) -> Path:
    """Peak milling error with the fitted model (and its propagated 95 % band) beside
    the generating set's, per (case, controller)."""
    path = Path(path)
    fig, ax = plt.subplots(figsize=(7, 4))
    x = np.arange(len(groups))
    ax.errorbar(x - 0.1, [g["fit_max_error_um"] for g in groups],
                yerr=[g["uncertainty_um"] for g in groups], fmt="o", color="C0", capsize=4,
                label="fitted model (95 % band)")
    ax.plot(x + 0.1, [g["truth_max_error_um"] for g in groups], "s", color="C3",
            label="generating set")
    ax.set_xticks(x, [f"{g['case']}\n{g['controller']}" for g in groups], fontsize=8)
    ax.set_xlabel("case and controller")
    ax.set_ylabel("peak milling error [um]")
    return _finish(fig, ax, title, path)


def sweep_figure(metrics: dict[str, list[tuple[float, float]]], key: str, path: str | Path,
                 title: str, labels: dict[str, str] | None = None) -> Path:
    """Each metric of a sweep against one varied key (one panel per metric, a panel only
    for a metric with points).  ``key`` is the x axis label (the key and its unit),
    ``labels`` each metric's y axis label (its name by default)."""
    path = Path(path)
    labels = labels or {}
    names = [m for m, pts in metrics.items() if pts] or list(metrics)[:1]
    fig, axes = plt.subplots(1, len(names), figsize=(4.5 * len(names), 3.6), squeeze=False)
    for ax, name in zip(axes[0], names, strict=True):
        pts = sorted(metrics.get(name, []))
        if pts:
            ax.plot([p[0] for p in pts], [p[1] for p in pts], "o-", ms=4)
        else:
            ax.text(0.5, 0.5, f"no finite {name} in any run", ha="center", va="center",
                    transform=ax.transAxes, fontsize=8)
        ax.set_xlabel(key)
        ax.set_ylabel(labels.get(name, name))
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    save_png(fig, path, dpi=110)
    return path


def robust_figure(rows: list[dict], path: str | Path, title: str) -> Path:
    """Each candidate's fraction of mismatch draws within tolerance against its nominal
    case ii peak, per controller kind."""
    path = Path(path)
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for i, kind in enumerate(KINDS):
        sel = [r for r in rows if r.get("controller") == kind and "error" not in r]
        ax.plot([r["nominal_case_ii_um"] for r in sel],
                [r["fraction_meeting_tolerance"] for r in sel], "o", ms=4, alpha=0.7,
                color=f"C{i}", label=kind)
        base = [r for r in sel if r.get("candidate") == 0]
        if base:
            ax.plot(base[0]["nominal_case_ii_um"], base[0]["fraction_meeting_tolerance"], "*",
                    ms=14, color=f"C{i}", markeredgecolor="k",
                    label=f"{kind}: the config's own weights")
    ax.axhline(0.95, color="C3", ls="--", lw=0.8, label="95 % target")
    ax.set_xlabel("nominal case ii peak [um]")
    ax.set_ylabel("fraction of mismatch draws within tolerance [1]")
    return _finish(fig, ax, title, path)
