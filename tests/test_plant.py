"""Generalized plant (22): interconnection vs the transfer matrix, state counts, A1-A5."""

from __future__ import annotations

import numpy as np
import pytest

from hystctl.control.assumptions import check_assumptions
from hystctl.control.plant import (
    build_generalized_plant,
    entrywise_realization,
    physical_interconnection,
    state_counts,
)
from hystctl.control.statespace import freqresp_of, minimal_realization
from hystctl.control.weights import WeightsConfig, design_weights
from hystctl.errors import SynthesisError
from hystctl.experiments.synth import SynthConfig, prepare, vary
from hystctl.transducer import PAPER_TRANSDUCER


@pytest.fixture(scope="module")
def weights_ii():
    return design_weights(WeightsConfig(), "ii")


def test_interconnection_equals_transfer_matrix(weights_ii) -> None:
    # Reference: (22) entry by entry from the individual frequency responses.
    # Same rational functions evaluated two ways, so 1e-9 relative per entry.
    f = np.logspace(-1, 4, 60)
    w = {n: freqresp_of(s, f)[:, 0, 0] for n, s in weights_ii.items()}
    P = PAPER_TRANSDUCER.frequency_response(f)
    We, Wr, Wd, Wn, Ws = w["W_e"], w["W_r"], w["W_d"], w["W_n"], w["W_s"]
    ref = np.zeros((f.size, 3, 5), complex)
    ref[:, 0] = np.stack([We * Wr, -We * P * Wd, -We * Wn, -We * Ws, -We * P], axis=1)
    ref[:, 1, 4] = weights_ii.W_u
    ref[:, 2] = np.stack([Wr, -P * Wd, -Wn, -Ws, -P], axis=1)
    G, _ = physical_interconnection(PAPER_TRANSDUCER, weights_ii)
    got = freqresp_of(G, f)
    for i in range(3):
        for j in range(5):
            scale = max(np.abs(ref[:, i, j]).max(), 1e-300)
            np.testing.assert_allclose(got[:, i, j], ref[:, i, j], atol=1e-9 * scale)


@pytest.mark.parametrize("case, before, after", [("ii", 71, 32), ("iii", 77, 35)])
def test_state_counts(case, before, after) -> None:
    # Counts derived by hand (docs/README): entrywise = 69 + 2 n_d, minimal = 31 + n_d with
    # n_d = 1 (ii) or 4 (iii); the paper reports 70 -> 31.
    ws = design_weights(WeightsConfig(), case)
    gp = build_generalized_plant(PAPER_TRANSDUCER, ws)
    c = state_counts(PAPER_TRANSDUCER, ws, gp)
    assert (c.entrywise, c.entrywise_minimal, c.interconnection, c.interconnection_minimal) == (
        before, after, after, after)
    # the reduced entrywise realization has the same transfer matrix (1e-6 relative)
    ew = entrywise_realization(PAPER_TRANSDUCER, ws, gp.u_scale, gp.e_scale)
    mr = minimal_realization(ew)
    f = np.logspace(-1, 4, 40)
    a, b = freqresp_of(gp.system(), f), freqresp_of(mr, f)
    assert np.abs(a - b).max() <= 1e-6 * np.abs(a).max()


def test_a3_normalization_and_report(weights_ii) -> None:
    gp = build_generalized_plant(PAPER_TRANSDUCER, weights_ii)
    np.testing.assert_allclose(gp.D12.T @ gp.D12, np.eye(1))
    np.testing.assert_allclose(gp.D21 @ gp.D21.T, np.eye(1))
    # u_scale = 1 / W_u (paper's W_u = 5e-6), e_scale = |D of W_n|
    assert gp.u_scale == pytest.approx(1 / 5e-6)
    report = {c.name: c for c in check_assumptions(gp)}
    for name in ("A2", "A3", "A4", "A5-reduced"):
        assert report[name].passed, report[name].detail
        assert report[name].enforced, name
    # the W_e mode is what makes A2 / A5 marginal: A2 margin eps_e = 1e-8 exactly; A5 is
    # the filter Hamiltonian's eps_e / rho(H) (rho ~ 8.1e3 1/s, the fastest W_s / P pole
    # pair), below AXIS_TOL: the full A5 fails, is reported as such, and is not enforced
    # because the structural treatment solves A5-reduced.
    assert report["A2"].margin == pytest.approx(1e-8, rel=1e-6)
    # rel=2e-2: the margin divides by rho(H) of the filter Hamiltonian, this check by
    # rho(A); measured rho(H) = 8.114e3 vs rho(A) = 8.016e3 1/s (min |Re l(H)| = 1e-8
    # exactly), so the margin 1.232e-12 lies 1.2 % below 1e-8 / rho(A) = 1.248e-12.
    rho = np.abs(np.linalg.eigvals(gp.A)).max()
    assert report["A5"].margin == pytest.approx(1e-8 / rho, rel=2e-2)
    assert not report["A5"].passed and not report["A5"].enforced
    assert not report["A1"].enforced


def test_a5_report_and_riccati_share_one_tolerance() -> None:
    # With the full filter treatment, A5 is enforced; it must refuse exactly the eps_e for
    # which the filter Riccati solve would refuse (same Hamiltonian, same AXIS_TOL), and
    # pass where it succeeds.  Measured thresholds: A5 margin 3.7e-10 at eps_e = 3e-6
    # (refused), 1.2e-9 at 1e-5 (solved); the solver's bound is 1e-9 * 8.1e3 = 8.1e-6 1/s.
    from hystctl.control.synthesis import AXIS_TOL, SynthesisSettings, h2_synthesis

    for eps in (3e-6, 1e-5):
        cfg = vary(vary(SynthConfig(), "weights.error.pole", eps),
                   "synthesis.filter_treatment", "full")
        weights = design_weights(cfg.weights, "ii")
        gp = build_generalized_plant(PAPER_TRANSDUCER, weights)
        a5 = {c.name: c for c in check_assumptions(gp, "full")}["A5"]
        assert a5.enforced and a5.tolerance == AXIS_TOL
        try:
            h2_synthesis(gp, SynthesisSettings(filter_treatment="full"))
            solved = True
        except SynthesisError:
            solved = False
        assert a5.passed == solved, (eps, a5.margin)
        if not solved:
            with pytest.raises(SynthesisError, match="assumption A5 fails"):
                prepare(cfg, "ii")


def test_case_iii_a1_reported_not_enforced() -> None:
    # Case iii: the transducer modes are reachable from w only through the 10 Hz 4th-order
    # W_d (gain ~4e-9 at 1.28 kHz), so A1's PBH margin is ~7e-14 (<= FAIL_TOL 1e-13).  The
    # run goes on because A1 is not needed by (29) / (32); the report must say so.
    _, _, checks = prepare(SynthConfig(), "iii")
    a1 = {c.name: c for c in checks}["A1"]
    assert not a1.passed and not a1.enforced and "not enforced" in a1.detail


def test_violated_assumptions_are_named() -> None:
    with pytest.raises(SynthesisError, match="A3.*sensor_noise"):
        prepare(vary(SynthConfig(), "weights.sensor_noise.gain", 0.0), "ii")
    with pytest.raises(SynthesisError, match="A3.*control"):
        prepare(vary(SynthConfig(), "weights.control", 0.0), "ii")
    with pytest.raises(SynthesisError, match="A2.*error.pole"):
        prepare(vary(SynthConfig(), "weights.error.pole", 0.0), "ii")


def test_minimal_realization_of_a_defective_system() -> None:
    # A Jordan block (defective A: no residues) plus a mode C sees but B cannot reach:
    # the fallback (python-control's minreal, slycot TB01PD) keeps the 2 states of the
    # Jordan block.  Reference: the transfer function 1 / (s + 1)^2, by hand; agreement
    # to rounding (1e-12 relative).
    import control

    A = np.array([[-1.0, 1.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -3.0]])
    sys = control.ss(A, [[0.0], [1.0], [0.0]], [[1.0, 0.0, 1.0]], [[0.0]])
    red = minimal_realization(sys)
    assert red.nstates == 2
    f = np.array([0.1, 1.0, 10.0])
    s = 2j * np.pi * f
    np.testing.assert_allclose(freqresp_of(red, f)[:, 0, 0], 1.0 / (s + 1.0) ** 2, rtol=1e-12)
