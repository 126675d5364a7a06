"""``python -m hystctl.warmup``, which ``make setup`` runs: it drives every kernel family
it names and leaves their compiled code in numba's cache."""

from __future__ import annotations

import re
from pathlib import Path

from hystctl.warmup import warm

REPO = Path(__file__).resolve().parents[1]


def test_setup_warms_the_kernels_after_installing() -> None:
    recipe = re.search(r"^setup:\n((?:\t.*\n)+)", (REPO / "Makefile").read_text(), re.M)
    lines = recipe.group(1).splitlines()
    assert any("pip install" in line for line in lines)
    assert lines[-1].strip() == "$(BIN)/python -m hystctl.warmup"


def test_the_warm_up_runs_every_family_it_names() -> None:
    # on a warm cache (make setup ran it) this loads the kernels and runs short drives
    # (about 2 s); it fails if a family it names cannot run
    assert warm(samples_per_cycle=20) > 0.0
