"""Figure 7 style plot: inversion disturbance d, absolute and relative (PNG)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from hystctl.experiments.invert import InvertResult  # noqa: E402


def plot_inverse_errors(result: InvertResult, path: str | Path) -> Path:
    """Write Figure 7: (a) d [A/m] and (b) d / amplitude for both inverses; return the path."""
    path = Path(path)
    fig, (ax_a, ax_b) = plt.subplots(2, 1, figsize=(7.0, 6.0), sharex=True)
    curves = (
        (result.algorithm1, f"Algorithm 1, $\\Delta H$ = {result.field_step:g} A/m", "C0"),
        (result.exact, "exact inverse", "C3"),
    )
    for inv, label, color in curves:
        ax_a.plot(result.time, inv.error, color=color, lw=0.8, label=label)
        ax_b.plot(result.time, inv.error / result.amplitude, color=color, lw=0.8, label=label)
    for sign in (1, -1):
        ax_a.axhline(sign * result.jump_bound, color="0.5", ls=":", lw=0.8)
    ax_a.plot([], [], color="0.5", ls=":", label="largest relay jump")
    ax_a.set_ylabel("d [A/m]")
    ax_a.set_title("(a) disturbance d = M(H_inv) - M_target")
    ax_a.legend(loc="upper right", fontsize=8)
    ax_b.set_ylabel(f"d / {result.amplitude:.3g}")
    ax_b.set_xlabel("time [s]")
    ax_b.set_title("(b) relative disturbance")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120, format="png")
    plt.close(fig)
    return path
