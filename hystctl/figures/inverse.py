"""Figure 7 style plot: inversion disturbance d, absolute and relative (PNG)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from hystctl.experiments.invert import InvertResult  # noqa: E402
from hystctl.figures import save_png  # noqa: E402


def plot_inverse_errors(result: InvertResult, path: str | Path) -> Path:
    """Write Figure 7: (a) d [A/m] and (b) d / amplitude for both inverses; return the path."""
    path = Path(path)
    fig, (ax_a, ax_b) = plt.subplots(2, 1, figsize=(7.0, 6.0), sharex=True)
    curves = (
        (result.algorithm1, f"Algorithm 1, $\\Delta H$ = {result.field_step:g} A/m", "C0"),
        (result.exact, "exact inverse", "C3"),
    )
    for inv, label, color in curves:
        peak = float(np.max(np.abs(inv.error)))
        ax_a.plot(result.time, inv.error * 1e-3, color=color, lw=0.8,
                  label=f"{label}: max |d| {peak * 1e-3:.3g} kA/m")
        ax_b.plot(result.time, 100 * inv.error / result.amplitude, color=color, lw=0.8,
                  label=f"{label}: max {100 * peak / result.amplitude:.2g} %")
    for sign in (1, -1):
        ax_a.axhline(sign * result.jump_bound * 1e-3, color="0.5", ls=":", lw=0.8)
    ax_a.plot([], [], color="0.5", ls=":",
              label=f"largest relay jump +-{result.jump_bound * 1e-3:.3g} kA/m")
    window = f"t = {result.time[0]:.3g}-{result.time[-1]:.3g} s"
    ax_a.set_ylabel("d [kA/m]")
    ax_a.set_title(f"(a) disturbance d = M(H_inv) - M_target; max |d| over {window}",
                   fontsize=10)
    ax_a.legend(loc="upper right", fontsize=7)
    ax_b.set_ylabel(f"d / amplitude {result.amplitude * 1e-3:.3g} kA/m [%]")
    ax_b.set_xlabel("time [s]")
    ax_b.set_title(f"(b) relative disturbance (cf. Fig. 7b); max over {window}", fontsize=10)
    ax_b.legend(loc="upper right", fontsize=7)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    return save_png(fig, path, dpi=120)
