"""The homogenized energy model (14): fast compiled step against the plain reference.

The reference is :meth:`HomogenizedEnergyModel.step_reference` (vectorized rule
(8) over every relay, written independently of the sorted-threshold walk).  The
tolerance 1e-9 is the issue's; it is applied relative to the magnetization
scale (the saturated irreversible magnetization), because both implementations
round an N-term weighted sum, whose absolute error is set by that scale and not
by the current M (which passes through zero).
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from hystctl.models.hem import HomogenizedEnergyModel
from hystctl.models.parameters import TERFENOL_D, HEMParameters, QuadratureSettings

SMALL = QuadratureSettings(coercive_points=8, interaction_points=8, points_per_panel=4)
FULL = QuadratureSettings()  # 32 x 32


@pytest.fixture(scope="module")
def model() -> HomogenizedEnergyModel:
    return HomogenizedEnergyModel(TERFENOL_D, SMALL)


@pytest.fixture(scope="module")
def model32() -> HomogenizedEnergyModel:
    return HomogenizedEnergyModel(TERFENOL_D, FULL)


def _reference(model: HomogenizedEnergyModel, field: np.ndarray) -> np.ndarray:
    st_ = model.initial_state(float(field[0]))
    return np.array([model.step_reference(st_, float(h)) for h in field])


def _drive(seed: int, n: int, amplitude: float) -> np.ndarray:
    """A random drive with many reversals and nested minor loops [A/m]."""
    rng = np.random.default_rng(seed)
    knots = rng.uniform(-amplitude, amplitude, size=n // 10 + 2)
    knots *= rng.uniform(0.05, 1.0, size=knots.size)  # minor loops of all sizes
    x = np.linspace(0, knots.size - 1, n)
    return np.interp(x, np.arange(knots.size), knots)


@given(
    seed=st.integers(0, 2**31 - 1),
    amplitude=st.floats(1e2, 6e4),
    kind=st.sampled_from(["demagnetized", "positive", "negative"]),
)
def test_fast_step_matches_reference(seed: int, amplitude: float, kind: str) -> None:
    params = HEMParameters(**{**TERFENOL_D.__dict__, "initial_orientation": kind})
    m = HomogenizedEnergyModel(params, SMALL)
    field = _drive(seed, 400, amplitude)
    ref = _reference(m, field)
    st_ = m.initial_state(float(field[0]))
    fast = np.array([m.step(st_, float(h)) for h in field])
    scale = m.saturation_irreversible
    np.testing.assert_allclose(fast, ref, rtol=0, atol=1e-9 * scale)
    # the whole-trajectory loop gives the same numbers as the per-sample fast step
    np.testing.assert_array_equal(m.magnetization(field), fast)


def test_fast_step_long_run_no_drift(model32: HomogenizedEnergyModel) -> None:
    # 20 000 samples of a 32 x 32 model through ~2000 reversals: the incremental
    # sum would drift without its periodic exact recomputation.
    field = _drive(7, 20_000, 5e4)
    fast = model32.magnetization(field)
    st_ = model32.initial_state(float(field[0]))
    ref = np.array([model32.step_reference(st_, float(h)) for h in field])
    np.testing.assert_allclose(fast, ref, rtol=0, atol=1e-9 * model32.saturation_irreversible)
    # and the state agrees relay by relay at the end
    st_fast = model32.initial_state(float(field[0]))
    for h in field:
        model32.step(st_fast, float(h))
    np.testing.assert_array_equal(st_fast.orientation, st_.orientation)


def test_magnetization_leaves_given_state_untouched(model: HomogenizedEnergyModel) -> None:
    st_ = model.initial_state(0.0)
    model.step(st_, 3e4)
    before = st_.copy()
    model.magnetization(np.linspace(3e4, -3e4, 50), state=st_)
    np.testing.assert_array_equal(st_.orientation, before.orientation)
    assert st_.field == before.field
    assert model.magnetization(np.empty(0)).size == 0


def test_copy_is_independent(model: HomogenizedEnergyModel) -> None:
    st_ = model.initial_state(0.0)
    snap = st_.copy()
    model.step(st_, 2e4)
    assert not np.array_equal(st_.orientation, snap.orientation)
    assert model.step(snap, 0.0) == pytest.approx(model.output(model.initial_state(0.0)))


def test_step_reference_then_fast_step_stays_consistent(model: HomogenizedEnergyModel) -> None:
    # Mixing the two steps on one state: step_reference invalidates the cached sum.
    field = _drive(3, 200, 4e4)
    st_a, st_b = model.initial_state(0.0), model.initial_state(0.0)
    for k, h in enumerate(field):
        a = model.step(st_a, float(h)) if k % 2 else model.step_reference(st_a, float(h))
        b = model.step_reference(st_b, float(h))
        assert a == pytest.approx(b, abs=1e-9 * model.saturation_irreversible)


@given(seed=st.integers(0, 2**31 - 1), lo=st.floats(-4e4, 4e4), span=st.floats(10.0, 4e4))
def test_minor_loops_close(seed: int, lo: float, span: float) -> None:
    # Return-point memory of the Preisach-type relay model: after any history,
    # cycling between two fields returns every relay to the same orientation from
    # the first cycle on, so M repeats (to the round-off of the incremental sum,
    # ~1e-15 of the scale; 1e-12 leaves margin).
    m = HomogenizedEnergyModel(TERFENOL_D, SMALL)
    history = _drive(seed, 100, 5e4)
    hi = lo + span
    cycle = np.concatenate([np.linspace(lo, hi, 20), np.linspace(hi, lo, 20)])
    state = m.initial_state(float(history[0]))
    for h in history:
        m.step(state, float(h))
    cycles, ends = [], []
    for _ in range(3):
        cycles.append(np.array([m.step(state, float(h)) for h in cycle]))
        ends.append(state.orientation.copy())
    np.testing.assert_array_equal(ends[0], ends[1])
    np.testing.assert_array_equal(ends[1], ends[2])
    atol = 1e-12 * m.saturation_irreversible
    np.testing.assert_allclose(cycles[1], cycles[2], rtol=0, atol=atol)
    assert cycles[0][-1] == pytest.approx(cycles[1][-1], abs=atol)


def test_determinism(model32: HomogenizedEnergyModel) -> None:
    field = _drive(11, 3000, 5e4)
    a = model32.magnetization(field)
    b = model32.magnetization(field)
    np.testing.assert_array_equal(a, b)


def test_monotone_along_branches(model32: HomogenizedEnergyModel) -> None:
    # (14) with slope > 0 and up-only switching on a rising field: M never decreases.
    up = np.linspace(-6e4, 6e4, 4001)
    out = model32.magnetization(np.concatenate([up, up[::-1]]))
    assert np.all(np.diff(out[: up.size]) > 0)
    assert np.all(np.diff(out[up.size:]) < 0)


def test_affine_between_switches(model32: HomogenizedEnergyModel) -> None:
    # Far past saturation no relay switches: M is affine with the model's slope.
    out = model32.magnetization(np.array([0.0, 2e5, 3e5, 4e5]))
    assert (out[3] - out[2]) / 1e5 == pytest.approx(model32.slope, rel=1e-9)
    # every relay up: M = slope H + offset + saturated irreversible part
    assert out[3] == pytest.approx(
        model32.slope * 4e5 + model32.offset + model32.saturation_irreversible, rel=1e-12
    )


def test_time_shape_checked(model: HomogenizedEnergyModel) -> None:
    with pytest.raises(ValueError, match="time has shape"):
        model.magnetization(np.zeros(5), time=np.zeros(4))
