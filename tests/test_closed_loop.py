"""The closed-loop milling engine: kernels, exact plant discretization, the loop itself.

The controller used here is a PI law designed in this file (crossover ~100 Hz, well
below the 1.28 kHz plant resonance); the synthesized H2/H-infinity controllers are
exercised in tests/test_cli_simulate.py.
"""

from __future__ import annotations

import control
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from hystctl.control.plant import plant_system
from hystctl.control.statespace import zoh
from hystctl.errors import SimulationError
from hystctl.inverse import Algorithm1Inverse, ExactInverse
from hystctl.models import relay_kernels as kern
from hystctl.models.hem import HomogenizedEnergyModel
from hystctl.models.parameters import TERFENOL_D, QuadratureSettings
from hystctl.simulation import kernels
from hystctl.simulation.closed_loop import (
    LoopSettings,
    SensorNoise,
    bias_state,
    relay_arrays,
    simulate,
)
from hystctl.simulation.reference import ReferenceTrajectory
from hystctl.transducer import PAPER_TRANSDUCER

PLANT = plant_system(PAPER_TRANSDUCER)
QUAD = QuadratureSettings(coercive_points=16, interaction_points=16)
MODEL = HomogenizedEnergyModel(TERFENOL_D, QUAD)
# A short reference (5 Hz stroke) keeps each run to ~0.6 s of simulated time.
SHORT = ReferenceTrajectory(ramp_start=0.02, ramp_end=0.12, milling_start=0.2, end_time=0.6,
                            stroke_frequency=5.0)


def pi_controller(ki: float = 3e12, corner_hz: float = 100.0) -> control.StateSpace:
    """u = (kp + ki/s) e; |K P| = 1 near 100 Hz with the plant's DC gain 2.14e-10 m/(A/m)."""
    kp = ki / (2 * np.pi * corner_hz)
    return control.ss(np.zeros((1, 1)), np.ones((1, 1)), np.array([[ki]]), np.array([[kp]]))


def test_relay_kernel_matches_vectorized_reference() -> None:
    # Reference: HomogenizedEnergyModel.step_reference (every relay, vectorized rule (8)),
    # run on the bias state and the model tuple the loop hands to the shared kernels.
    rng = np.random.default_rng(1)
    fields = np.cumsum(rng.normal(0, 4e3, 400))
    arrays = relay_arrays(MODEL)
    st = bias_state(MODEL, 0.0)
    got = np.empty_like(fields)
    kern.trajectory(arrays[0], arrays[1], arrays[2], st.orientation, st.cache, st.field,
                    fields, *arrays[3:], got)
    ref = MODEL.initial_state(0.0)
    want = np.array([MODEL.step_reference(ref, h) for h in fields])
    # Incremental sum vs full sum: round-off only (1e-9 of the 5e5 A/m scale).
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-6)
    np.testing.assert_array_equal(st.orientation, ref.orientation)


class _ReferenceStepModel:
    """The model with its plain vectorized step: Algorithm1Inverse then runs its Python loop."""

    def initial_state(self, field: float = 0.0):
        return MODEL.initial_state(field)

    def step(self, state, field: float, dt: float = 0.0) -> float:
        return MODEL.step_reference(state, field)


def test_algorithm1_kernel_in_the_loop_matches_plain_algorithm1() -> None:
    # Reference: Algorithm 1 as published, the plain Python loop of Algorithm1Inverse
    # over the vectorized reference step (no compiled code).  The loop's kernel call,
    # from the bias state, gives the same fields up to the incremental-sum round-off.
    t = np.linspace(0, 2, 600)
    target = 3e5 * np.sin(2 * np.pi * t) + 5e4 * np.sin(2 * np.pi * 7 * t)
    arrays = relay_arrays(MODEL)
    st = bias_state(MODEL, 0.0)
    got = []
    h = st.field
    for m in target:
        h, _, _, _ = kern.algorithm1_step(arrays[0], arrays[1], arrays[2], st.orientation,
                                          st.cache, h, *arrays[3:], m, 50.0,
                                          kernels.NO_STEP_LIMIT)
        got.append(h)
    want = Algorithm1Inverse(_ReferenceStepModel(), field_step=50.0).invert(target, 0.0)
    np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-6)


def test_exact_kernel_in_the_loop_is_exact_up_to_a_relay_jump() -> None:
    # Reference: the forward model (step_reference) run on the returned fields, and
    # hystctl.inverse.ExactInverse's jump bound (largest single-relay jump of M).  The
    # loop takes the switched side inside a jump: ExactInverse(nearest_side=False).
    t = np.linspace(0, 2, 600)
    target = 3e5 * np.sin(2 * np.pi * t) + 5e4 * np.sin(2 * np.pi * 7 * t)
    arrays = relay_arrays(MODEL)
    st = bias_state(MODEL, 0.0)
    got = []
    h = st.field
    for m in target:
        h, _, _ = kern.exact_inverse_step(arrays[0], arrays[1], arrays[2], st.orientation,
                                          st.cache, h, *arrays[3:], m, False)
        got.append(h)
    ref = MODEL.initial_state(0.0)
    realized = np.array([MODEL.step_reference(ref, h) for h in got])
    exact = ExactInverse(MODEL, nearest_side=False)
    assert np.max(np.abs(realized - target)) <= exact.jump_bound + 1e-6
    np.testing.assert_allclose(got, exact.invert(target, field0=0.0), rtol=1e-12, atol=1e-9)


def test_exact_plant_discretization_matches_solve_ivp() -> None:
    # Reference: scipy solve_ivp (Radau, rtol 1e-11) of (21) with the input held on each
    # sample; the matrix exponential is exact, so they agree to the ODE solver's accuracy.
    dt = 1e-4
    v = 1e5 * np.sin(np.arange(60) * 0.7)
    ad, bd = zoh(PLANT, dt)
    x = np.zeros(2)
    xs = []
    for vk in v:
        x = ad @ x + bd[:, 0] * vk
        xs.append(x[0])
    z = np.zeros(2)
    ref = []
    for vk in v:
        sol = solve_ivp(lambda _t, s, vk=vk: PLANT.A @ s + PLANT.B[:, 0] * vk, (0, dt), z,
                        method="Radau", rtol=1e-11, atol=1e-18)
        z = sol.y[:, -1]
        ref.append(z[0])
    np.testing.assert_allclose(xs, ref, rtol=1e-6, atol=1e-14)


def test_case_i_matches_python_control_sampled_loop() -> None:
    # Reference: python-control (an independent tool): ZOH-sample P and K, close the
    # loop y = PK/(1+PK) (r - s) and run forced_response.  Same sampled system, so the
    # positions agree to round-off relative to the 1e-4 m stroke.
    settings = LoopSettings(control_rate=10_000.0)
    noise = SensorNoise()
    k = pi_controller()
    res = simulate("case-i", k, PLANT, MODEL, SHORT, noise, settings)
    dt = 1.0 / settings.control_rate
    pd = control.sample_system(control.ss(*PAPER_TRANSDUCER.state_space()), dt, "zoh")
    kd = control.sample_system(control.ss(k.A, k.B, k.C, k.D), dt, "zoh")
    loop = control.feedback(pd * kd, 1)
    resp = control.forced_response(loop, T=res.t, U=res.r - noise(res.t))
    np.testing.assert_allclose(res.y, np.ravel(resp.outputs), rtol=0, atol=1e-12)
    assert not res.unstable and np.all(res.d == 0.0)


@pytest.mark.parametrize("case, quadrature", [("case-iii", QUAD),
                                                ("case-ii", QuadratureSettings())])
def test_halving_the_step_changes_peak_error_by_under_5_percent(case, quadrature) -> None:
    # The convergence criterion.  Case iii (forward model only) checks the
    # integration; case ii adds the inverse, whose error depends on the sample rate by
    # design, so it uses the default 32x32 quadrature (smaller relay jumps; measured
    # 6.49 -> 6.35 um, 2 %; the 16x16 model changes by 7 %).
    model = HomogenizedEnergyModel(TERFENOL_D, quadrature)
    coarse = simulate(case, pi_controller(), PLANT, model, SHORT, SensorNoise(),
                      LoopSettings(control_rate=20_000.0))
    fine = simulate(case, pi_controller(), PLANT, model, SHORT, SensorNoise(),
                    LoopSettings(control_rate=40_000.0))
    a, b = coarse.metrics.max_error_um, fine.metrics.max_error_um
    assert abs(a - b) / b < 0.05


def test_unstable_run_stops_early_and_is_flagged() -> None:
    # Positive feedback (negated PI gains) diverges within a few ms.
    bad = pi_controller()
    bad = control.ss(bad.A, bad.B, -bad.C, -bad.D)
    res = simulate("case-iii", bad, PLANT, MODEL, SHORT, SensorNoise(), LoopSettings())
    assert res.unstable and res.metrics.unstable
    assert res.t[-1] < SHORT.end_time / 2
    assert not res.metrics.meets_tolerance
    assert np.isnan(res.metrics.max_error_um)


def test_bad_inputs_raise_simulation_errors() -> None:
    with pytest.raises(SimulationError, match="unknown case"):
        simulate("case-iv", pi_controller(), PLANT, MODEL, SHORT)
    two_in = control.ss(np.zeros((1, 1)), np.ones((1, 2)), np.ones((1, 1)), np.zeros((1, 2)))
    with pytest.raises(SimulationError, match="2 inputs; expected 1"):
        simulate("case-i", two_in, PLANT, MODEL, SHORT)
    sampled = control.sample_system(pi_controller(), 1e-4, "zoh")
    with pytest.raises(SimulationError, match="discrete-time system"):
        simulate("case-i", sampled, PLANT, MODEL, SHORT)
    # 2.6 kHz resolves the 1.28 kHz resonance (Nyquist) but the sampled PI loop is unstable
    # there (spectral radius 1.15, from check_sampled_stability); 1 kHz does not resolve it.
    with pytest.raises(SimulationError, match="too large for a stable sampled loop"):
        simulate("case-i", pi_controller(), PLANT, MODEL, SHORT,
                 settings=LoopSettings(control_rate=2_600.0))
    with pytest.raises(SimulationError, match="below twice the plant's 1276 Hz"):
        simulate("case-i", pi_controller(), PLANT, MODEL, SHORT,
                 settings=LoopSettings(control_rate=1_000.0))


def test_step_convergence_is_never_claimed_over_the_threshold_or_unmeasured() -> None:
    # The shipped case iii H-infinity run measured 5.66 um at 20 kHz and 6.24 um at 40 kHz
    # (9.3 % of the finer peak): that is over the 5 % and must not read converged.
    from hystctl.simulation.closed_loop import step_convergence

    bad = step_convergence(20_000.0, 5.66, 6.24, 0.05)
    assert bad.measured and not bad.converged
    assert bad.relative_change == pytest.approx(abs(5.66 - 6.24) / 6.24)
    assert bad.halved_step_rate == 40_000.0
    good = step_convergence(20_000.0, 1.679, 1.651, 0.05)  # case ii H2: 1.7 %
    assert good.measured and good.converged
    for peaks in ((float("nan"), 1.0), (1.0, float("nan"))):  # an unstable run: NaN peak
        none = step_convergence(20_000.0, *peaks)
        assert not none.measured and not none.converged and none.note


def test_error_diagnostics_find_the_planted_lines_and_quarter_peaks() -> None:
    # A synthetic error on the default reference: 0.4 um at the 1 Hz stroke, 0.9 um at
    # 20 Hz, 1.0 um at the 60 Hz tone, plus a 3 um bump only where r is in the upper
    # quarter of the stroke.  The 2 s window holds whole periods of every line, so the
    # Hann-windowed amplitudes are exact up to leakage from the bump (tolerance 0.05 um).
    from hystctl.simulation.closed_loop import error_diagnostics
    from hystctl.simulation.reference import ReferenceTrajectory

    ref = ReferenceTrajectory()
    t = np.arange(int(ref.end_time * 20_000) + 1) / 20_000
    r = ref(t)
    w = 2 * np.pi * t
    e = 0.4e-6 * np.sin(w) + 0.9e-6 * np.sin(20 * w) + 1.0e-6 * np.sin(60 * w)
    upper = (t >= ref.metrics_start) & (r >= ref.hold_position + ref.stroke / 4)
    bump = np.zeros_like(t)
    bump[np.flatnonzero(upper)[:200]] = 3.0e-6
    dg = error_diagnostics(t, r, e + bump, ref, tone_frequency=60.0)
    assert dg.dominant_frequency_hz == pytest.approx(20.0, abs=0.5)
    assert dg.dominant_amplitude_um == pytest.approx(0.9, abs=0.05)
    assert dg.stroke_amplitude_um == pytest.approx(0.4, abs=0.05)
    assert dg.tone_amplitude_um == pytest.approx(1.0, abs=0.05)
    assert dg.upper_quarter_max_error_um > 3.0
    assert dg.lower_quarter_max_error_um <= 0.4 + 0.9 + 1.0 + 1e-9
    assert dg.hold_dominant_frequency_hz == pytest.approx(20.0, abs=2.0)
