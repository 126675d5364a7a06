"""Rate dependence in the closed loop: the compiled dynamic step, its inverse, the loop.

The rod may carry Bertotti's dynamic field (``DynamicLossHEM``, a diagnosed
``rate_dependence``); the compiled loop steps it with
``relay_kernels.dynamic_advance`` and, when the inverse's model has the same field,
adds the field the inverse's own step needs.  References: the relay sweep of
``models.extensions`` (a second implementation of the same implicit step, which walks
its own sorted copies of the thresholds) and the quasi-static loop itself.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from hystctl.errors import SimulationError
from hystctl.models import relay_kernels as kern
from hystctl.models.extensions import DynamicLoss, DynamicLossHEM, SensorDelay
from hystctl.simulation.closed_loop import bias_state, loop_model, relay_arrays, simulate
from tests.test_closed_loop import MODEL, PLANT, SHORT, pi_controller

#: M range of the model's major loop [A/m]: the scale of every tolerance below.
M_RANGE = float(np.ptp(MODEL.magnetization(3e5 * np.sin(np.linspace(0, 3 * np.pi, 400)))))

fields = st.lists(st.floats(-1.5e5, 1.5e5, allow_nan=False), min_size=2, max_size=60)
strengths = st.tuples(st.sampled_from([0.0, 1e-6, 3e-5, 1e-3]),
                      st.sampled_from([0.0, 1e-2, 1.0, 20.0]))


@settings(max_examples=20, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(h=fields, tau_g=strengths, dt=st.sampled_from([1e-5, 5e-5, 1e-3]))
def test_dynamic_step_matches_the_relay_sweep(h, tau_g, dt) -> None:
    # Two implementations of one implicit equation (the sweep sorts its own copies of
    # the thresholds, the step walks the model's shared sorted arrays); they agree to
    # round-off of the M range (1e-9), not bit for bit (different summation order).
    tau, g = tau_g
    model = DynamicLossHEM(MODEL, tau, g)
    h = np.asarray(h)
    t = np.arange(h.size) * dt
    state = model.initial_state(0.0)
    stepped = [model.step(state, float(x), dt) for x in h]
    # the sweep's first sample has dt = 0 (quasi-static): give the step the same
    swept = model.magnetization(np.concatenate(([0.0], h)), np.concatenate(([0.0], t + dt)))
    np.testing.assert_allclose(stepped, swept[1:], rtol=0, atol=1e-9 * M_RANGE)


@settings(max_examples=20, deadline=None, derandomize=True)
@given(targets=st.lists(st.floats(-6e5, 6e5, allow_nan=False), min_size=2, max_size=60),
       tau_g=strengths)
def test_dynamic_inverse_after_forward_is_the_identity(targets, tau_g) -> None:
    # The inverse the loop runs: the exact static inverse finds the effective field h
    # of each target, and the applied field is h + D(x) of the step it asks for.  The
    # rate-dependent rod driven by those fields must land where the static inverse's
    # own model did (to round-off), i.e. on the target up to one relay's jump.
    tau, g = tau_g
    dt = 5e-5
    arrays = relay_arrays(MODEL)
    inv = bias_state(MODEL, 0.0)
    h_eff, m_prev, applied, reached = inv.field, 0.0, [], []
    m_prev = float(MODEL.output(inv))
    for target in targets:
        h_eff, m_new, _ = kern.exact_inverse_step(arrays[0], arrays[1], arrays[2],
                                                  inv.orientation, inv.cache, h_eff,
                                                  *arrays[3:], float(target), False)
        applied.append(h_eff + kern.dynamic_field(m_new, m_prev, dt, tau, g))
        reached.append(m_new)
        m_prev = m_new
    rod = DynamicLossHEM(MODEL, tau, g)
    state = rod.initial_state(0.0)
    realized = [rod.step(state, float(x), dt) for x in applied]
    np.testing.assert_allclose(realized, reached, rtol=0, atol=1e-9 * M_RANGE)


def test_zero_dynamic_field_is_the_quasi_static_loop_bit_for_bit() -> None:
    base = simulate("case-ii", pi_controller(), PLANT, MODEL, SHORT)
    wrapped = DynamicLossHEM(MODEL, 0.0, 0.0)
    same = simulate("case-ii", pi_controller(), PLANT, wrapped, SHORT, inverse_model=wrapped)
    assert np.array_equal(base.e, same.e) and np.array_equal(base.d, same.d)
    assert DynamicLoss().wrap(MODEL) is MODEL


@pytest.mark.parametrize("inverse", ["algorithm1", "exact"])
def test_a_matching_dynamic_inverse_cancels_the_rods_dynamic_field(inverse) -> None:
    # Reference: the quasi-static loop.  With the same dynamic field in the rod and in
    # the inverse's model, the rod's relays see the effective field the static inverse
    # chose, so d and e are the quasi-static loop's to round-off; with the base inverse
    # the dynamic field stays in d (measured: max |d| 4.2e4-6.6e4 against 3.1e4 A/m for
    # tau = 3e-5 and 1e-4 s on this 5 Hz reference).
    from hystctl.simulation.closed_loop import LoopSettings

    settings_ = LoopSettings(inverse=inverse)
    base = simulate("case-ii", pi_controller(), PLANT, MODEL, SHORT, settings=settings_)
    for tau in (3e-5, 1e-4):
        rod = DynamicLossHEM(MODEL, tau, 0.0)
        matched = simulate("case-ii", pi_controller(), PLANT, rod, SHORT, settings=settings_,
                           inverse_model=rod)
        trusting = simulate("case-ii", pi_controller(), PLANT, rod, SHORT,
                            settings=settings_, inverse_model=MODEL)
        np.testing.assert_allclose(matched.d, base.d, rtol=0, atol=1e-9 * M_RANGE)
        assert matched.metrics.max_error_um == pytest.approx(base.metrics.max_error_um,
                                                             rel=1e-9)
        assert np.max(np.abs(trusting.d)) > 1.3 * np.max(np.abs(base.d))
        assert trusting.metrics.max_error_um > base.metrics.max_error_um


def test_the_loop_refuses_models_it_cannot_run() -> None:
    with pytest.raises(SimulationError, match="rod model is a SensorDelay"):
        loop_model(SensorDelay(MODEL, 1e-4), "rod")
    with pytest.raises(SimulationError, match="inverse model is a SensorDelay"):
        simulate("case-ii", pi_controller(), PLANT, MODEL, SHORT,
                 inverse_model=SensorDelay(MODEL, 1e-4))
