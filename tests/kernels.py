"""The other OpenBLAS kernel that the verdict-stability tests run a subprocess on."""

from __future__ import annotations

import os

KERNEL = "Prescott"
"""``OPENBLAS_CORETYPE`` of the other kernel: the oldest x86-64 one (SSE only, other
blocking and summation order)."""


def other_kernel_env() -> dict[str, str | None]:
    """Environment for a subprocess on another OpenBLAS kernel than this process's.

    ``OPENBLAS_CORETYPE=Prescott``, unless this run already uses it (the issue asks for
    one ``make all`` under that variable): then the subprocess drops the variable
    (None: remove it) and runs the machine's own kernel.
    """
    if os.environ.get("OPENBLAS_CORETYPE", "").lower() == KERNEL.lower():
        return {"OPENBLAS_CORETYPE": None}
    return {"OPENBLAS_CORETYPE": KERNEL}
