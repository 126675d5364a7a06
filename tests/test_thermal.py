"""Thermally activated kernel (5)-(6): limits and the magnetic after-effect."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from hystctl.errors import ConfigError
from hystctl.models import thermal
from hystctl.models.hem import HomogenizedEnergyModel
from hystctl.models.nonparametric import RelayWeights
from hystctl.models.parameters import TERFENOL_D, HEMParameters, QuadratureSettings
from hystctl.models.thermal import ThermalHEM, ThermalParameters, ThermalRelays, ThermalState

Q16 = QuadratureSettings(coercive_points=16, interaction_points=16)
RELAY = HomogenizedEnergyModel(TERFENOL_D, Q16)
SCALE = RELAY.saturation_irreversible


def _drive(seed: int, n: int, amplitude: float) -> np.ndarray:
    rng = np.random.default_rng(seed)
    knots = rng.uniform(-amplitude, amplitude, size=n // 20 + 2)
    knots *= rng.uniform(0.05, 1.0, size=knots.size)
    return np.interp(np.linspace(0, knots.size - 1, n), np.arange(knots.size), knots)


@given(seed=st.integers(0, 2**31 - 1), rate=st.sampled_from([1e-3, 1.0, 1e3]))
def test_zero_temperature_limit_is_the_relay_model(seed: int, rate: float) -> None:
    # kT/V -> 0: rates inside the wells vanish, only over-barrier switching is
    # left, which is the relay kernel (8).  kT/V = 1e-9 A^2/m^2 leaves a thermal
    # band of sqrt(2 eta kT/V ln(dt/tau)) < 1e-3 A/m around each threshold,
    # which a random drive does not hit; the tolerance is round-off of the sum.
    model = ThermalHEM(TERFENOL_D, Q16, ThermalParameters(1e-9, 1e-9))
    field = _drive(seed, 400, 5e4)
    time = np.arange(field.size) / (rate * 1e3)
    np.testing.assert_allclose(
        model.magnetization(field, time), RELAY.magnetization(field), rtol=0, atol=1e-9 * SCALE
    )


def test_no_elapsed_time_is_the_relay_model_and_minor_loops_close() -> None:
    # dt = 0 (quasi-static drive, time=None): nothing relaxes, even at finite
    # kT/V; the model is the relay model, whose minor loops close.
    model = ThermalHEM(TERFENOL_D, Q16, ThermalParameters(5e4, 1e-9))
    cycle = np.concatenate([np.linspace(-2e3, 1.5e4, 30), np.linspace(1.5e4, -2e3, 30)])
    field = np.concatenate([_drive(3, 200, 4e4), cycle, cycle])
    out = model.magnetization(field)
    np.testing.assert_allclose(out, RELAY.magnetization(field), rtol=0, atol=1e-9 * SCALE)
    np.testing.assert_allclose(out[-30:], out[-90:-60], rtol=0, atol=1e-9 * SCALE)


def test_quasi_static_limit_closes_minor_loops_at_finite_temperature() -> None:
    # Quasi-static in the thermal sense: each cycle is short against the
    # relaxation times of every relay still in its well; the loop closes to
    # within what creeps in one cycle (checked to be small against the loop).
    model = ThermalHEM(TERFENOL_D, Q16, ThermalParameters(200.0, 1e-9))
    cycle = np.concatenate([np.linspace(0.0, 1.2e4, 50), np.linspace(1.2e4, 0.0, 50)])
    field = np.concatenate([_drive(5, 200, 4e4), cycle, cycle, cycle])
    time = np.arange(field.size) * 1e-3
    out = model.magnetization(field, time)
    loop = np.ptp(out[-100:])
    assert abs(out[-1] - out[-101]) < 1e-3 * loop
    assert abs(out[-1] - out[-201]) < 1e-3 * loop


def test_after_effect_grows_like_log_time() -> None:
    # Magnetic after-effect: at a held field, relays below their threshold cross
    # by thermal activation at times tau exp(barrier V/kT); a broad barrier
    # distribution spreads them uniformly over log(t), so M grows by a similar
    # amount per decade (Neel / Street-Woolley log-t law).  With 64 x 64 relays
    # and kT/V = 5e4 A^2/m^2 the creep window holds ~10 relay barriers per
    # decade; the factor-4 spread allowed between decades is the graininess of
    # the discrete population.  A single relaxation time would put nearly
    # everything into one or two decades.
    q = QuadratureSettings(coercive_points=64, interaction_points=64)
    model = ThermalHEM(TERFENOL_D, q, ThermalParameters(5e4, 1e-9))
    ramp_t = np.linspace(0.0, 1e-3, 101)
    hold_t = 1e-3 + np.logspace(-2, 3, 6)  # 1e-2 .. 1e3 s after the ramp
    field = np.concatenate([np.linspace(0.0, 8e3, 101), np.full(hold_t.size, 8e3)])
    m = model.magnetization(field, np.concatenate([ramp_t, hold_t]))
    per_decade = np.diff(m[101:])
    assert np.all(per_decade > 0)
    assert per_decade.max() / per_decade.min() < 4.0
    assert per_decade.max() < 0.4 * per_decade.sum()


def test_creep_direction_and_equilibrium() -> None:
    # Held long enough (1e30 s: with kT/V = 5e5 A^2/m^2 every barrier, at most
    # (H_c + |h|)^2 / (2 eta) ~ 3e7 A^2/m^2, is crossed) a population reaches the
    # two-state equilibrium x_eq = 1 / (1 + exp(-2 H_c h V / (eta kT))) of (6).
    thermal = ThermalParameters(5e5, 1e-9)
    model = ThermalHEM(TERFENOL_D, QuadratureSettings(8, 8, 4), thermal)
    state = model.initial_state(0.0)
    m_before = model.step(state, 3e3, 0.0)
    m_after = model.step(state, 3e3, 1e30)
    assert m_after > m_before
    h = 3e3 + model.relay_interaction_fields
    inside = np.abs(h) < model.relay_coercive_fields
    hc = model.relay_coercive_fields
    x_eq = 1.0 / (1.0 + np.exp(-2.0 * hc * h / (TERFENOL_D.reciprocal_slope * 5e5)))
    np.testing.assert_allclose(state.x_plus[inside], x_eq[inside], rtol=0, atol=1e-12)


def test_step_matches_trajectory_and_state_copy() -> None:
    model = ThermalHEM(TERFENOL_D, Q16, ThermalParameters(2e3, 1e-9))
    field = _drive(8, 300, 3e4)
    time = np.cumsum(np.full(field.size, 1e-3))
    whole = model.magnetization(field, time)
    st_: ThermalState = model.initial_state(float(field[0]))
    snap = st_.copy()
    dts = np.concatenate([[0.0], np.diff(time)])
    stepped = np.array([model.step(st_, float(h), float(d)) for h, d in zip(field, dts,
                                                                              strict=True)])
    np.testing.assert_array_equal(whole, stepped)
    assert not np.array_equal(snap.x_plus, st_.x_plus)
    np.testing.assert_array_equal(model.magnetization(field, time), whole)  # deterministic


def test_bad_parameters() -> None:
    for bad in ({"thermal_energy_density": 0.0}, {"attempt_time": -1.0},
                {"thermal_energy_density": float("nan")}):
        with pytest.raises(ConfigError, match="ThermalParameters"):
            ThermalParameters(**bad)
    with pytest.raises(ConfigError, match="kernel_strain"):
        ThermalHEM(HEMParameters(kernel_strain=1e-4), Q16)
    model = ThermalHEM(TERFENOL_D, Q16)
    with pytest.raises(ValueError, match="dt"):
        model.step(model.initial_state(), 1.0, -1.0)
    with pytest.raises(ValueError, match="non-decreasing"):
        model.magnetization(np.zeros(3), np.array([0.0, 1.0, 0.5]))


def _reference_trajectory(model: ThermalHEM, field: np.ndarray, time: np.ndarray):
    """(6) integrated exactly per step for every relay, no relay skipped (numpy)."""
    eta, kt, tau = model.switching_constants()
    hc, he, w = model.relay_coercive_fields, model.relay_interaction_fields, model.relay_weights
    x = model.initial_state(float(field[0])).x_plus.copy()
    dts = np.diff(time, prepend=time[0])
    out = np.empty(field.size)
    for k, (hk, dt) in enumerate(zip(field, dts, strict=True)):
        h = hk + he
        b_plus, b_minus = (hc + h) ** 2 / (2 * eta), (hc - h) ** 2 / (2 * eta)
        if dt > 0:
            with np.errstate(over="ignore", under="ignore"):
                rate_dt = (np.exp(np.log(dt / tau) - np.minimum(b_plus, b_minus) / kt)
                           * (1 + np.exp(-np.abs(b_plus - b_minus) / kt)))
                x_eq = 1 / (1 + np.exp(-2 * hc * h / (eta * kt)))
                inside = np.abs(h) < hc
                x = np.where(inside, x_eq + (x - x_eq) * np.exp(-rate_dt), x)
        x = np.where(h >= hc, 1.0, np.where(h <= -hc, 0.0, x))
        out[k] = model.slope * hk + model.offset + model.jump_scale * float(w @ (2 * x - 1))
    return out


@pytest.mark.parametrize("kt", [2e3, 5e4, 5e5])
def test_frozen_relays_skipped_change_nothing(kt: float) -> None:
    # The compiled kernel skips relays whose relaxation over a step is below
    # exp(FROZEN_EXPONENT) of their distance to equilibrium (the round-off of a fraction
    # in [0, 1]).  Reference: every relay updated by the exact solution of (6), in numpy.
    # Ramps, a long hold and a reversal, cold to hot; 1e-12 of the M range allows the
    # order of the sum, nothing more.
    model = ThermalHEM(TERFENOL_D, Q16, ThermalParameters(kt, 1e-9))
    field = np.concatenate([np.linspace(0, 9e3, 120), np.full(80, 9e3),
                            np.linspace(9e3, -4e3, 150), np.full(60, -4e3)])
    time = np.concatenate([np.linspace(0, 1e-2, 120), 1e-2 + np.logspace(-4, 2, 80),
                           100.01 + np.linspace(0, 1e-2, 150),
                           100.02 + np.logspace(-4, 3, 60)])
    m = model.magnetization(field, time)
    ref = _reference_trajectory(model, field, time)
    np.testing.assert_allclose(m, ref, rtol=0, atol=1e-12 * np.ptp(ref))


def test_the_creep_control_flattens_only_the_holds() -> None:
    # The creep's negative control (causes.thermal_relaxation.CONTROL, a refutation
    # test): the same model's M with each hold flat at the model's own mean there.  On
    # a ramp - hold - ramp record the model creeps in the hold (kT/V = 5e4 A^2/m^2, as
    # in the after-effect test above); the control equals the model outside the hold
    # bit for bit and is constant inside it at the model's mean.  A file without a
    # hold is no variant of the control.
    from hystctl.diagnosis.causes.thermal_relaxation import CONTROL
    from hystctl.measurements import Experiment

    model = ThermalHEM(TERFENOL_D, Q16, ThermalParameters(5e4, 1e-9))
    field = np.concatenate([np.linspace(0.0, 8e3, 200), np.full(300, 8e3),
                            np.linspace(8e3, -8e3, 200)])
    time = np.arange(field.size) * 1e-3
    dwell = Experiment("dwell", field, np.zeros(field.size), time)
    ramp = Experiment("ramp", field[:200], np.zeros(200), time[:200])
    assert CONTROL.refutes
    assert {k for v in CONTROL.variants([ramp, dwell]).values() for k in v} == {1}
    m = model.magnetization(field, time)
    # the hold: every sample at 8e3 A/m (the up ramp's last, the 300 held ones and the
    # down ramp's first)
    held = slice(199, 501)
    assert np.ptp(m[held]) > 1e-3 * np.ptp(m)  # it creeps there
    ctrl = CONTROL.predict(model, dwell, None)
    outside = np.ones(field.size, bool)
    outside[held] = False
    np.testing.assert_array_equal(ctrl[outside], m[outside])
    np.testing.assert_allclose(ctrl[held], m[held].mean(), rtol=1e-15)


def _lab_drive(seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Ramps, exact holds at a constant sample time, a noisy field channel and a jump
    past saturation: every path of the banded kernel ([A/m], [s])."""
    rng = np.random.default_rng(seed)
    ramp = _drive(seed, 300, 3e4)
    hold = np.full(int(rng.integers(50, 200)), ramp[-1])
    noisy = np.linspace(ramp[-1], -2e4, 200) + rng.normal(0.0, 30.0, 200)
    field = np.concatenate([ramp, hold, noisy, np.full(100, -2e4), [6e4], np.full(50, 6e4),
                            np.linspace(6e4, 0.0, 100)])
    return field, np.arange(field.size) * float(rng.choice([1e-5, 1e-3, 1e-1]))


def _relay_models(kt: float) -> list:
    """ThermalHEM (relays already sorted by (H_c, H_e)), and ThermalRelays on the same
    relays shuffled (uneven groups of equal H_c, the order a density gives) and in
    reverse order (a sorting permutation that is its own inverse)."""
    hem = ThermalHEM(TERFENOL_D, Q16, ThermalParameters(kt, 1e-9))
    n = hem.relay_weights.size
    models = [hem]
    for order in (np.random.default_rng(0).permutation(n)[:200], np.arange(n)[::-1]):
        weights = RelayWeights(hem.relay_coercive_fields[order],
                               hem.relay_interaction_fields[order],
                               hem.jump_scale * hem.relay_weights[order], 0.1, 5.0)
        models.append(ThermalRelays(weights, ThermalParameters(
            kt * TERFENOL_D.reciprocal_slope, 1e-9)))
    return models


@given(seed=st.integers(0, 2**31 - 1), kt=st.sampled_from([1e-6, 2e3, 5e4, 5e5]))
def test_banded_kernel_is_the_stepped_one(seed: int, kt: float) -> None:
    # The trajectory kernel (_banded_trajectory) visits only the relays that can move
    # in a step and repeats each relay's last step through a hold; the reference is
    # model.step (_relax: every relay, every step).  Both the populations and M must
    # agree bit for bit (the same arithmetic, _move, and the same sum in the model's
    # order), so the diagnosis' verdicts cannot move with the kernel.  kT/V from frozen
    # (1e-6) to hot (5e5 A^2/m^2); relays sorted already (ThermalHEM), shuffled and
    # reversed (_relay_models).
    field, time = _lab_drive(seed)
    dts = np.diff(time, prepend=time[0])
    for model in _relay_models(kt):
        state = model.initial_state(float(field[0]))
        order, rank, hc, he, starts = model._bands
        x = state.x_plus.copy() if order is None else state.x_plus[order]
        banded = np.empty(field.size)
        thermal._banded_trajectory(hc, he, model._relays()[2], rank, starts, x, field, dts,
                                   *model.switching_constants(), model.slope, model.offset,
                                   model.jump_scale, banded)
        stepped = np.array([model.step(state, float(h), float(d))
                            for h, d in zip(field, dts, strict=True)])
        np.testing.assert_array_equal(x, state.x_plus if order is None
                                      else state.x_plus[order])
        np.testing.assert_array_equal(banded, stepped)
        np.testing.assert_array_equal(model.magnetization(field, time), banded)


def test_non_finite_field_uses_the_plain_kernel() -> None:
    # A NaN field sample gives NaN there and leaves the populations as _relax leaves
    # them (no comparison holds): the banded kernel's edges would call it saturated.
    model = ThermalHEM(TERFENOL_D, Q16, ThermalParameters(5e4, 1e-9))
    field = np.concatenate([np.linspace(0.0, 8e3, 50), [np.nan], np.linspace(8e3, 0, 50)])
    time = np.arange(field.size) * 1e-3
    m = model.magnetization(field, time)
    state = model.initial_state(0.0)
    stepped = np.array([model.step(state, float(h), float(d))
                        for h, d in zip(field, np.diff(time, prepend=0.0), strict=True)])
    np.testing.assert_array_equal(np.isnan(m), np.isnan(field))
    np.testing.assert_array_equal(m, stepped)


def _relax_as_written(hc, he, w, x, field, dt, eta, kt, tau) -> float:
    """The kernel of (6) as first written (before the banded trajectory), in plain
    Python: every relay, every step; return sum w (2 x - 1) in order."""
    import math

    s = 0.0
    log_dt_tau = math.log(dt / tau) if dt > 0.0 else -math.inf
    reach = log_dt_tau + 40.0
    frozen = math.sqrt(2.0 * eta * kt * reach) if reach > 0.0 else -1.0
    for r in range(x.size):
        h, c = field + he[r], hc[r]
        if h >= c:
            x[r] = 1.0
        elif h <= -c:
            x[r] = 0.0
        elif dt > 0.0 and c - abs(h) < frozen:
            a = c - abs(h)
            exponent = log_dt_tau - a * a / (2.0 * eta * kt)
            if exponent > -40.0:
                q = 2.0 * c * abs(h) / (eta * kt)
                e = math.exp(-q) if q < 40.0 else 0.0
                x_eq = 1.0 / (1.0 + e) if h >= 0.0 else e / (1.0 + e)
                if exponent > math.log(40.0):
                    x[r] = x_eq
                else:
                    x[r] = x_eq + (x[r] - x_eq) * math.exp(-(math.exp(exponent) * (1.0 + e)))
        s += w[r] * (2.0 * x[r] - 1.0)
    return s


def _blocked_sum(w: np.ndarray, x: np.ndarray) -> float:
    """sum_r w_r (2 x_r - 1) in the kernel's blocked order (thermal module doc), written
    out in plain Python: blocks of 8 relays, groups of 8 blocks, each sum from 0.0."""
    terms = [float(wr) * (2.0 * float(xr) - 1.0) for wr, xr in zip(w, x, strict=True)]
    blocks = []
    for b in range(0, len(terms), 8):
        acc = 0.0
        for t in terms[b:b + 8]:
            acc += t
        blocks.append(acc)
    s = 0.0
    for g in range(0, len(blocks), 8):
        acc = 0.0
        for v in blocks[g:g + 8]:
            acc += v
        s += acc
    return s


@pytest.mark.parametrize("kt", [2e3, 5e4])
def test_trajectory_is_the_kernel_as_first_written(kt: float) -> None:
    # The diagnosis' verdicts were first measured with this arithmetic.  The banded
    # kernel (and its skips: frozen relays, relays at x_eq, held samples) must give its
    # populations bit for bit, and M as the blocked sum of them bit for bit; the blocked
    # sum (2026-12-25, the sum is recomputed only where relays moved) differs from the
    # sum in order by round-off alone: within 1e-13 of M's range (measured 4e-15 of
    # a sample; the sweep's verdicts are stable under 1e-12 perturbations of the data,
    # `make stability-pass`).  On ramps, a hold and a noisy field, ThermalHEM's order.
    model = _relay_models(kt)[0]
    field, time = _lab_drive(11)
    field, time = field[::3].copy(), time[::3].copy()
    eta, kt_, tau = model.switching_constants()
    hc, he, w = model._relays()
    x = model.initial_state(float(field[0])).x_plus.copy()
    dts = np.diff(time, prepend=time[0])
    in_order, blocked = [], []
    for h, d in zip(field, dts, strict=True):
        s = _relax_as_written(hc, he, w, x, float(h), float(d), eta, kt_, tau)
        in_order.append(model.slope * h + model.offset + model.jump_scale * s)
        blocked.append(model.slope * h + model.offset + model.jump_scale * _blocked_sum(w, x))
    m = model.magnetization(field, time)
    np.testing.assert_array_equal(m, np.array(blocked))
    np.testing.assert_allclose(m, np.array(in_order), rtol=0, atol=1e-13 * np.ptp(m))
