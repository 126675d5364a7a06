"""Shared fixtures.  Hypothesis runs derandomized (seeded) so property tests are repeatable."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from hypothesis import HealthCheck, settings

settings.register_profile(
    "hystctl",
    derandomize=True,
    deadline=None,
    max_examples=25,
    suppress_health_check=[HealthCheck.too_slow],
)
settings.load_profile("hystctl")

REPO = Path(__file__).resolve().parents[1]
#: The shared folder beside the checkout (tests may read measured data from it).
SHARED = Path(os.environ.get("HYSTCTL_SHARED", REPO.parent / "shared"))
MEASURED = SHARED / "data" / "measured"


@pytest.fixture
def measured_dir() -> Path:
    if not MEASURED.is_dir():
        pytest.skip(f"measured data not found at {MEASURED}")
    return MEASURED
