"""Inverses of (14): Algorithm 1 (Section 2.2) and the exact threshold-walking inverse.

Every check runs the returned fields back through the forward model's
*reference* step (vectorized rule (8), independent of the compiled kernels), so
the inverses are checked against the model, not against themselves.
Round-off tolerance: 1e-9 of the model's magnetization scale (its saturated
irreversible magnetization), as in tests/test_hem.py: the affine solve loses
a few ulps of the terms slope*H ~ 1e5 A/m.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from hystctl.errors import ConfigError, SimulationError
from hystctl.inverse import Algorithm1Inverse, ExactInverse
from hystctl.models.hem import HomogenizedEnergyModel
from hystctl.models.parameters import TERFENOL_D, QuadratureSettings

SMALL = QuadratureSettings(coercive_points=8, interaction_points=8, points_per_panel=4)
MODEL = HomogenizedEnergyModel(TERFENOL_D, SMALL)
SCALE = MODEL.saturation_irreversible
ROUNDOFF = 1e-9 * SCALE
THRESHOLDS = np.concatenate([MODEL.relays.up, MODEL.relays.down])


def _reference_forward(model: HomogenizedEnergyModel, field: np.ndarray, field0: float = 0.0):
    st_ = model.initial_state(field0)
    return np.array([model.step_reference(st_, float(h)) for h in field]), st_


def _targets(seed: int, n: int, amplitude: float) -> np.ndarray:
    """A random magnetization signal with reversals and minor loops [A/m]."""
    rng = np.random.default_rng(seed)
    knots = rng.uniform(-amplitude, amplitude, size=n // 8 + 2)
    knots *= rng.uniform(0.05, 1.0, size=knots.size)
    return np.interp(np.linspace(0, knots.size - 1, n), np.arange(knots.size), knots)


def _at_a_switch(field: np.ndarray) -> np.ndarray:
    """Samples whose field is a relay threshold or the float next to one."""
    gap = np.min(np.abs(field[:, None] - THRESHOLDS[None, :]), axis=1)
    return gap <= 2.0 * np.spacing(np.abs(field) + 1.0)


@given(seed=st.integers(0, 2**31 - 1), amplitude=st.floats(1e3, 4.5e5),
       nearest=st.booleans())
def test_exact_inverse_round_trip(seed: int, amplitude: float, nearest: bool) -> None:
    inv = ExactInverse(MODEL, nearest_side=nearest)
    target = _targets(seed, 160, amplitude)
    field = inv.invert(target)
    m, _ = _reference_forward(MODEL, field)
    d = m - target
    # its own error report is the true error
    np.testing.assert_allclose(inv.last_errors, d, rtol=0, atol=ROUNDOFF)
    jump = _at_a_switch(field)
    # between switching events: round-off
    assert np.all(np.abs(d[~jump]) <= ROUNDOFF)
    # at a switch: within the jump (half of it on the nearer side)
    assert np.all(np.abs(d) <= inv.error_bound + ROUNDOFF)
    assert inv.error_bound == pytest.approx(inv.jump_bound * (0.5 if nearest else 1.0))


def test_jump_bound_is_largest_relay_jump() -> None:
    # A relay flip moves M by 2 C M_R (eta/eta') w_ij (14); the bound is the largest.
    expected = 2 * TERFENOL_D.density_scale * TERFENOL_D.remanence * MODEL.relays.weights.max()
    assert ExactInverse(MODEL).jump_bound == pytest.approx(expected, rel=1e-12)


@given(seed=st.integers(0, 2**31 - 1), amplitude=st.floats(1e3, 4e5),
       field_step=st.sampled_from([2.0, 50.0, 500.0]))
def test_algorithm1_error_bounded_by_its_step(seed: int, amplitude: float,
                                              field_step: float) -> None:
    inv = Algorithm1Inverse(MODEL, field_step)
    target = _targets(seed, 60, amplitude)
    field = inv.invert(target)
    m, _ = _reference_forward(MODEL, field)
    d = m - target
    np.testing.assert_allclose(inv.last_errors, d, rtol=0, atol=ROUNDOFF)
    # target and realized M both lie in the M-range of the final Delta-H step
    assert np.all(np.abs(d) <= inv.last_brackets + ROUNDOFF)
    # a step with no switch inside spans slope * Delta-H, and there the
    # interpolation is exact: the error is round-off
    smooth = np.isclose(inv.last_brackets, MODEL.slope * field_step, rtol=1e-9)
    assert np.all(np.abs(d[smooth]) <= ROUNDOFF)


def test_algorithm1_step_matches_invert_and_keeps_state() -> None:
    inv = Algorithm1Inverse(MODEL, 2.0)
    target = _targets(5, 40, 3e5)
    whole = inv.invert(target)
    state = inv.initial_state(0.0)
    stepped = np.array([inv.step(state, float(t)) for t in target])
    np.testing.assert_array_equal(whole, stepped)
    # the inverse's own model state is the forward model's state at the returned field
    _, fwd = _reference_forward(MODEL, whole)
    np.testing.assert_array_equal(state.model_state.orientation, fwd.orientation)
    assert state.field == whole[-1]
    # dM = 0: the published loop would not terminate; H_prev is returned
    assert inv.step(state, state.magnetization) == whole[-1]


class _PlainModel:
    """MODEL with its vectorized reference step: Algorithm1Inverse runs its Python loop."""

    def initial_state(self, field: float = 0.0):
        return MODEL.initial_state(field)

    def step(self, state, field: float, dt: float = 0.0) -> float:
        return MODEL.step_reference(state, field)


@given(seed=st.integers(0, 2**31 - 1), field_step=st.sampled_from([2.0, 50.0, 500.0]))
def test_compiled_algorithm1_matches_plain_python_loop(seed: int, field_step: float) -> None:
    # Reference: the published Algorithm 1 as a plain Python loop over the vectorized
    # reference step (no compiled code).  Same walk and same interpolation, so fields
    # and evaluation counts agree; only the incremental sum's round-off differs.
    target = _targets(seed, 60, 4e5)
    fast = Algorithm1Inverse(MODEL, field_step)
    plain = Algorithm1Inverse(_PlainModel(), field_step)  # type: ignore[arg-type]
    np.testing.assert_allclose(fast.invert(target), plain.invert(target), rtol=1e-12,
                               atol=1e-9)
    assert fast.last_evaluations == plain.last_evaluations
    np.testing.assert_allclose(fast.last_brackets, plain.last_brackets, rtol=0, atol=ROUNDOFF)


@given(seed=st.integers(0, 2**31 - 1), field_step=st.sampled_from([2.0, 50.0, 500.0]))
def test_full_sum_algorithm1_is_the_same_algorithm(seed: int, field_step: float) -> None:
    # The bench's cost reference (every forward evaluation a full O(N) sum (14), as
    # Section 2.2 costs it) must be the same algorithm as the incremental one: same
    # fields and evaluation counts (tolerance: round-off of a 64-term sum, 1e-9 of the
    # saturation scale, as in the plain-loop test above)
    target = _targets(seed, 60, 4e5)
    fast = Algorithm1Inverse(MODEL, field_step)
    h_fast = fast.invert(target)
    full = Algorithm1Inverse(MODEL, field_step)
    h = full.invert_full_sum(target)
    m = full.last_errors + target
    assert full.last_evaluations == fast.last_evaluations
    np.testing.assert_allclose(h, h_fast, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(m, MODEL.magnetization(h), rtol=0, atol=ROUNDOFF)


def test_algorithm1_out_of_range_raises_and_leaves_state() -> None:
    inv = Algorithm1Inverse(MODEL, 2.0, max_steps=10)
    state = inv.initial_state(0.0)
    before = state.copy()
    with pytest.raises(SimulationError, match="did not reach"):
        inv.step(state, 0.9 * SCALE)
    np.testing.assert_array_equal(state.model_state.orientation, before.model_state.orientation)
    assert state.field == before.field
    with pytest.raises(SimulationError, match="did not reach"):
        inv.invert(np.array([0.0, 0.9 * SCALE]))


def test_exact_step_matches_invert_and_keeps_state() -> None:
    inv = ExactInverse(MODEL)
    target = _targets(9, 200, 4e5)
    whole = inv.invert(target, field0=0.0)
    state = inv.initial_state(0.0)
    stepped = np.array([inv.step(state, float(t)) for t in target])
    np.testing.assert_array_equal(whole, stepped)
    _, fwd = _reference_forward(MODEL, whole)
    np.testing.assert_array_equal(state.model_state.orientation, fwd.orientation)
    # copies are independent snapshots
    snap = state.copy()
    inv.step(state, 0.0)
    assert snap.field == whole[-1]


@given(seed=st.integers(0, 2**31 - 1))
def test_forward_monotone_along_branches(seed: int) -> None:
    # The inverse relies on it: on a monotone field segment, M is monotone the same way.
    rng = np.random.default_rng(seed)
    knots = rng.uniform(-6e4, 6e4, size=12)
    pairs = zip(knots[:-1], knots[1:], strict=True)
    field = np.concatenate([np.linspace(a, b, 30) for a, b in pairs])
    m, _ = _reference_forward(MODEL, field, float(field[0]))
    dh, dm = np.diff(field), np.diff(m)
    assert np.all(dm[dh > 0] >= 0)
    assert np.all(dm[dh < 0] <= 0)


@given(seed=st.integers(0, 2**31 - 1), lo=st.floats(-3e5, 3e5), span=st.floats(1e3, 2e5))
def test_inverse_minor_loops_close(seed: int, lo: float, span: float) -> None:
    # After any history, cycling the target between two values repeats the
    # returned fields from the first cycle on (return-point memory).
    inv = ExactInverse(MODEL)
    cycle = np.concatenate([np.linspace(lo, lo + span, 15), np.linspace(lo + span, lo, 15)])
    target = np.concatenate([_targets(seed, 60, 4e5), cycle, cycle, cycle])
    field = inv.invert(target)
    n = cycle.size
    np.testing.assert_allclose(field[-n:], field[-2 * n:-n], rtol=1e-12, atol=1e-9)


def test_determinism() -> None:
    target = _targets(13, 300, 4e5)
    for inv in (ExactInverse(MODEL), Algorithm1Inverse(MODEL, 20.0)):
        np.testing.assert_array_equal(inv.invert(target), inv.invert(target))


def test_bad_inputs() -> None:
    for bad in (0.0, -2.0, float("nan"), float("inf")):
        with pytest.raises(ConfigError, match="field_step"):
            Algorithm1Inverse(MODEL, bad)
    with pytest.raises(TypeError, match="HomogenizedEnergyModel"):
        ExactInverse(object())  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="finite"):
        ExactInverse(MODEL).invert(np.array([0.0, np.nan]))
