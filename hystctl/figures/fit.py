"""Figure 6 style plot of a fit: data against model, M-H and strain-H, fit and validation."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from hystctl.experiments.fit import FitRunResult  # noqa: E402


def _rmse_text(rmse: dict, channel: str, exps: list) -> str:
    """``RMSE 3.1 kA/m (0.6 %), all 1200 samples``: the panel's metric and where it is
    taken (the percentage is of the data's range)."""
    value = rmse.get(channel) if rmse else None
    where = f"all {sum(int(e.field.size) for e in exps)} samples"
    if value is None:
        return f"no RMSE ({where})"
    size = (f"{value.absolute * 1e-3:.3g} kA/m" if channel == "M"
            else f"{value.absolute * 1e6:.3g}e-6")
    return f"RMSE {size} ({value.percent:.2g} %), {where}"


def plot_fit(result: FitRunResult, path: str | Path) -> Path:
    """Write a PNG at ``path``: rows M-H and strain-H; columns fit and validation data.

    The caller writes it atomically (:func:`hystctl.io.files.with_figure`).
    """
    path = Path(path)
    groups = [("fit", result.fit_experiments, result.fit_curves),
              ("validation", result.validate_experiments, result.validate_curves)]
    groups = [g for g in groups if g[1]]
    has_strain = any(e.strain is not None for _, exps, _ in groups for e in exps)
    rows = 2 if has_strain else 1
    fig, axes = plt.subplots(rows, len(groups), figsize=(5 * len(groups), 4 * rows),
                             squeeze=False)
    rmse = {"fit": result.fit_rmse, "validation": result.validate_rmse}
    for col, (label, exps, curves) in enumerate(groups):
        ax = axes[0, col]
        for e, (m, _) in zip(exps, curves, strict=True):
            ax.plot(e.field * 1e-3, e.magnetization * 1e-3, ".", ms=1.5, alpha=0.5,
                    label=f"data {e.name}")
            ax.plot(e.field * 1e-3, m * 1e-3, "-", lw=1.0, label=f"model {e.name}")
        ax.set(xlabel="H [kA/m]", ylabel="M [kA/m]",
               title=f"M-H, {label}: {_rmse_text(rmse[label], 'M', exps)}")
        ax.title.set_fontsize(9)
        ax.legend(fontsize=6)
        if has_strain:
            ax = axes[1, col]
            for e, (_, s) in zip(exps, curves, strict=True):
                if e.strain is None or s is None:
                    continue
                ax.plot(e.field * 1e-3, e.strain * 1e6, ".", ms=1.5, alpha=0.5,
                        label=f"data {e.name}")
                ax.plot(e.field * 1e-3, s * 1e6, "-", lw=1.0, label=f"model {e.name}")
            ax.set(xlabel="H [kA/m]", ylabel="strain [1e-6]",
                   title=f"strain-H, {label}: {_rmse_text(rmse[label], 'strain', exps)}")
            ax.title.set_fontsize(9)
            ax.legend(fontsize=6)
    try:
        fig.tight_layout()
        path.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(path, dpi=120, format="png")
    finally:
        plt.close(fig)
    return path
