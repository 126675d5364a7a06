"""Figure of the static-base validation: held-out loops against both predictions (PNG)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from hystctl.diagnosis.static import NONPARAMETRIC, PARAMETRIC, StaticValidation  # noqa: E402
from hystctl.figures import save_png  # noqa: E402


def plot_static_validation(result: StaticValidation, path: str | Path) -> Path:
    """Write a PNG at ``path``: one M-H panel per held-out loop (data, parametric and
    nonparametric predictions from the other loops) and a bar chart of the held-out
    errors per loop (extrapolated loops hatched)."""
    n = len(result.loops)
    fig, axes = plt.subplots(1, n + 1, figsize=(3.6 * (n + 1), 3.6), squeeze=False)
    axes = axes[0]
    for ax, r in zip(axes, result.loops, strict=False):
        ax.plot(r.field, r.magnetization, ".", ms=2, color="0.4", label="data")
        ax.plot(r.field, r.parametric_prediction, "-", lw=1.0,
                label=f"parametric {r.parametric_heldout:.2f} %")
        ax.plot(r.field, r.nonparametric_prediction, "-", lw=1.0,
                label=f"nonparametric {r.nonparametric_heldout:.2f} %")
        kind = "inside" if r.inside else "extrapolated"
        ax.set(xlabel="H [A/m]", ylabel="M [A/m]", title=f"{r.name} ({kind})")
        ax.title.set_fontsize(8)
        ax.legend(fontsize=6)
    ax = axes[-1]
    xs = np.arange(n)
    hatch = ["" if r.inside else "//" for r in result.loops]
    for dx, base in ((-0.2, PARAMETRIC), (0.2, NONPARAMETRIC)):
        bars = ax.bar(xs + dx, [r.heldout(base) for r in result.loops], 0.4, label=base)
        for b, h in zip(bars, hatch, strict=True):
            b.set_hatch(h)
    ax.set_xticks(xs, [r.name for r in result.loops], rotation=45, fontsize=6, ha="right")
    ax.set_ylabel("held-out RMSE [% of the loop's M range]")
    ax.set_title(f"held out (hatched: extrapolated); better: {result.better_base}", fontsize=8)
    ax.legend(fontsize=7)
    fig.tight_layout()
    return save_png(fig, path, dpi=110)
