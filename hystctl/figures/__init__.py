"""Figures (PNG).  Figure code only consumes result dataclasses; it computes no physics.

Every PNG is written through :func:`save_png`: atomically (a temporary beside the
target, renamed when complete), with the mode of :mod:`hystctl.io.files`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from hystctl.io.files import atomic_path


def save_png(fig: Any, path: str | Path, dpi: int) -> Path:
    """Write matplotlib figure ``fig`` as a PNG at ``path`` atomically and close it."""
    import matplotlib.pyplot as plt

    path = Path(path)
    try:
        with atomic_path(path) as tmp:
            fig.savefig(tmp, dpi=dpi, format="png")
    finally:
        plt.close(fig)
    return path
