"""``python -m hystctl.warmup``, which ``make setup`` runs: it drives every kernel family
it names and leaves their compiled code in numba's cache."""

from __future__ import annotations

import re
from pathlib import Path

from hystctl.diagnosis.generators import bouc_wen
from hystctl.inverse import Algorithm1Inverse  # noqa: F401  (loads the inverse kernels)
from hystctl.models import jiles_atherton, thermal
from hystctl.models.relay_kernels import algorithm1, exact, step
from hystctl.warmup import warm

REPO = Path(__file__).resolve().parents[1]


def test_setup_warms_the_kernels_after_installing() -> None:
    recipe = re.search(r"^setup:\n((?:\t.*\n)+)", (REPO / "Makefile").read_text(), re.M)
    lines = recipe.group(1).splitlines()
    assert any("pip install" in line for line in lines)
    assert lines[-1].strip() == "$(BIN)/python -m hystctl.warmup"


def test_the_warm_up_runs_every_family_it_names() -> None:
    # on a warm cache (make setup ran it) this loads the kernels and runs short drives
    # (about 2 s); afterwards each family it names has a compiled signature in this
    # process, so a warm-up that stops driving one fails here
    assert warm(samples_per_cycle=20) > 0.0
    for kernel in (thermal._banded_trajectory, thermal._trajectory, thermal._relax,
                   step.trajectory, jiles_atherton.trajectory, bouc_wen.trajectory,
                   algorithm1.algorithm1_trajectory,
                   algorithm1.algorithm1_full_sum_trajectory, exact.exact_inverse_trajectory):
        assert kernel.signatures, kernel.py_func.__qualname__
