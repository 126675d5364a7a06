"""Figures 12, 18 and 22 style plots for ``hystctl synth`` (PNG; no physics computed here)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from hystctl.figures import save_png  # noqa: E402


def plot_synthesis(path: str | Path, frequency: np.ndarray, weights: dict[str, np.ndarray],
                   S: np.ndarray, Sd: np.ndarray, title: str) -> Path:
    """Weights (Figure 12) and |S|, |S_d| (Figures 18 / 22) in one PNG.

    Parameters
    ----------
    frequency : ndarray
        [Hz].
    weights : dict
        name -> complex response of each weight on ``frequency``.
    S, Sd : ndarray
        Complex S [1] and S_d [m per A/m] on ``frequency``.
    """
    path = Path(path)
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.2))
    for name, resp in weights.items():
        mag = np.abs(resp)
        if np.any(mag > 0):
            axes[0].loglog(frequency, mag / mag.max(), label=f"{name} (peak {mag.max():.3g})")
    axes[0].set(xlabel="frequency [Hz]", ylabel="|W| / max |W| [1]",
                 title="weights (cf. Fig. 12), each over its peak")
    axes[0].set_ylim(1e-6, 2)
    axes[0].legend(fontsize=7)
    axes[1].semilogx(frequency, 20 * np.log10(np.abs(S)))
    axes[1].axhline(0.0, color="k", lw=0.5)
    for f0 in (1.0, 60.0):
        axes[1].axvline(f0, color="grey", lw=0.5, ls="--")
    s1, s60 = (float(np.interp(f0, frequency, np.abs(S))) for f0 in (1.0, 60.0))
    axes[1].set(xlabel="frequency [Hz]", ylabel="|S| [dB re 1]",
                title=f"sensitivity S (34): |S(1 Hz)| {s1:.3g}, |S(60 Hz)| {s60:.3g}\n"
                "(dashed: the 1 Hz stroke, the 60 Hz tone)")
    axes[2].semilogx(frequency, 20 * np.log10(np.abs(Sd)))
    axes[2].axvline(350.0, color="grey", lw=0.5, ls="--")
    axes[2].set(xlabel="frequency [Hz]", ylabel="|S_d| [dB re 1 m per A/m]",
                title="disturbance sensitivity S_d (35)\n(dashed: 350 Hz)")
    for ax in axes:
        ax.grid(True, which="both", lw=0.3)
    fig.suptitle(title)
    fig.tight_layout()
    return save_png(fig, path, dpi=110)
