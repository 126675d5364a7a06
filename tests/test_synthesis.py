"""H2 / H-infinity synthesis: certificates, slycot cross-check, eps_e independence."""

from __future__ import annotations

import numpy as np
import pytest
import slycot
from hypothesis import given, settings
from hypothesis import strategies as st

from hystctl.control.statespace import StateSpace, grid_peak, h2_norm, hinf_norm
from hystctl.control.synthesis import SynthesisSettings, closed_loop, closed_loop_norms
from hystctl.errors import SynthesisError
from hystctl.experiments.synth import SynthConfig, prepare, run_synth, synthesize, vary
from hystctl.transducer import PAPER_TRANSDUCER


@pytest.fixture(scope="module")
def designs():
    cfg = SynthConfig()
    return {k: run_synth(cfg, k, "ii") for k in ("h2", "hinf")}


def test_controllers_verified(designs) -> None:
    for kind, r in designs.items():
        a = r.analysis
        assert a.stable, kind
        cl = closed_loop(r.plant, r.synthesis.scaled)
        dense = np.logspace(-2, 4, 20000)
        peak, _ = grid_peak(cl, dense)
        if kind == "hinf":
            # Theorem 2 certificate: ||T||_inf < gamma from the grid and the norm routine
            assert peak <= r.synthesis.gamma and a.hinf_norm <= r.synthesis.gamma
        # Hamiltonian norm vs dense grid: grid <= norm <= grid (1 + 1e-4) near the peak
        assert peak <= a.hinf_norm * (1 + 1e-9)
        assert a.hinf_norm <= max(peak, a.hinf_grid) * (1 + 1e-4)


def test_h2_cost_formula(designs) -> None:
    # Zhou & Doyle Thm 14.7: ||T||_2^2 = tr(B1' X2 B1) + tr(F2 Y2 F2'); equal to the
    # Lyapunov norm of the closed loop up to rounding (1e-6).
    r = designs["h2"]
    assert r.analysis.h2_norm == pytest.approx(r.synthesis.h2_cost, rel=1e-6)


def test_hinf_gamma_against_frequencywise_bound(designs) -> None:
    # Independent lower bound: for the r channel, at each f no controller beats
    # |W_r| sqrt(a c / (a + c)), a = |W_e|^2, c = |W_u / P|^2 (minimize over S, with
    # K S = (1 - S) / P).  The bisection (rel_tol 1e-3) must land just above it.
    r = designs["hinf"]
    f = np.linspace(0.55, 0.75, 4001)
    a = np.abs(r.weights.W_e.freqresp(f)[:, 0, 0]) ** 2
    c = (r.weights.W_u / np.abs(PAPER_TRANSDUCER.frequency_response(f))) ** 2
    bound = (np.abs(r.weights.W_r.freqresp(f)[:, 0, 0]) * np.sqrt(a * c / (a + c))).max()
    assert bound <= r.synthesis.gamma_opt <= bound * (1 + 2e-3)


def test_eps_e_does_not_matter() -> None:
    # Issue requirement: |S| at 1 and 60 Hz and the closed-loop norms agree within 1 %
    # across eps_e = 1e-8 ... 1e-3 (the published value and a regularized one).
    f = np.array([1.0, 60.0])
    P = PAPER_TRANSDUCER.frequency_response(f)
    rows = {}
    for eps in (1e-8, 1e-5, 1e-3):
        cfg = vary(SynthConfig(), "weights.error.pole", eps)
        _, gp, _ = prepare(cfg, "ii")
        for kind in ("h2", "hinf"):
            r, _ = synthesize(gp, kind, cfg.synthesis)
            S = np.abs(1 / (1 + P * r.controller.frequency_response(f)[:, 0, 0]))
            h2, hinf, _ = closed_loop_norms(gp, r.scaled)
            rows[(kind, eps)] = np.array([S[0], S[1], h2, hinf])
    for kind in ("h2", "hinf"):
        ref = rows[(kind, 1e-8)]
        for eps in (1e-5, 1e-3):
            np.testing.assert_allclose(rows[(kind, eps)], ref, rtol=1e-2)


def test_structural_equals_full_filter_riccati() -> None:
    # At eps_e = 1e-3 the full filter Riccati equation is regular; the structural
    # Y = blkdiag(Y11, 0) must give the same controller response (1e-6 relative).
    cfg = vary(SynthConfig(), "weights.error.pole", 1e-3)
    _, gp, _ = prepare(cfg, "ii")
    a, _ = synthesize(gp, "h2", SynthesisSettings(filter_treatment="structural"))
    b, _ = synthesize(gp, "h2", SynthesisSettings(filter_treatment="full"))
    f = np.logspace(-1, 3, 50)
    ka, kb = a.controller.frequency_response(f), b.controller.frequency_response(f)
    np.testing.assert_allclose(ka, kb, rtol=1e-6)


def test_full_filter_riccati_is_singular_at_paper_eps() -> None:
    # The one-line reason (synthesis module doc): J2 has eigenvalues +-eps_e; at 1e-8
    # they are below the dom(Ric) tolerance, so the unstructured solve is refused.
    _, gp, _ = prepare(SynthConfig(), "ii")
    with pytest.raises(SynthesisError, match="imaginary axis"):
        synthesize(gp, "h2", SynthesisSettings(filter_treatment="full"))


def test_cross_check_slycot() -> None:
    # Independent tool: SLICOT via slycot.  H2: sb10hd's controller must give the same
    # closed-loop H2 norm (1 %).  H-infinity: sb10ad's returned gamma estimate is below
    # the norm its own controller achieves (measured: 0.158 vs 0.236), so we compare the
    # achieved closed-loop norm of sb10ad's controller with our gamma (1 %).
    cfg = vary(SynthConfig(), "weights.error.pole", 1e-3)
    _, gp, _ = prepare(cfg, "ii")
    G = gp.system()
    h2, h2_inf = synthesize(gp, "h2", cfg.synthesis)
    Ak, Bk, Ck, Dk, _ = slycot.sb10hd(G.n, 5, 3, 1, 1, G.A, G.B, G.C, G.D)
    ref_h2 = h2_norm(closed_loop(gp, StateSpace(Ak, Bk, Ck, Dk)))
    assert closed_loop_norms(gp, h2.scaled)[0] == pytest.approx(ref_h2, rel=1e-2)
    hinf = synthesize(gp, "hinf", cfg.synthesis)[0]
    out = slycot.sb10ad(G.n, 5, 3, 1, 1, 10.0, G.A, G.B, G.C, G.D, job=1, gtol=1e-4)
    ref_inf = hinf_norm(closed_loop(gp, StateSpace(*out[1:5])))[0]
    assert hinf.gamma_opt == pytest.approx(ref_inf, rel=1e-2)


def test_infeasible_gamma_range_is_bounded() -> None:
    _, gp, _ = prepare(SynthConfig(), "ii")
    with pytest.raises(SynthesisError, match="infeasible gamma range.*gamma_max"):
        synthesize(gp, "hinf", SynthesisSettings(gamma_max=0.1))


@settings(max_examples=4)
@given(st.floats(0.5, 2.0), st.floats(0.5, 2.0), st.floats(0.5, 2.0))
def test_hinf_norm_below_gamma_for_perturbed_gains(ks: float, kd: float, kn: float) -> None:
    # Property (Theorem 2): whatever the weight gains, the synthesized closed loop
    # satisfies ||T||_inf <= the reported gamma.
    base = SynthConfig()
    cfg = vary(base, "weights.sensor_tone.gain", base.weights.sensor_tone.gain * ks)
    cfg = vary(cfg, "weights.disturbance_ii.gain", base.weights.disturbance_ii.gain * kd)
    cfg = vary(cfg, "weights.sensor_noise.gain", base.weights.sensor_noise.gain * kn)
    _, gp, _ = prepare(cfg, "ii")
    r, _ = synthesize(gp, "hinf", cfg.synthesis)
    _, hinf, _ = closed_loop_norms(gp, r.scaled)
    assert hinf <= r.gamma


def test_norm_routine_matches_python_control_where_it_works() -> None:
    # Independent tool: python-control's norm (SLICOT ab13dd / Lyapunov) on the
    # eps_e = 1e-3 closed loop, where it works.  Ours is the Bruinsma-Steinbuch level
    # set with rel_tol 1e-6 (an upper bound, so within 1e-5) and an exact modal H2 norm.
    import control

    cfg = vary(SynthConfig(), "weights.error.pole", 1e-3)
    _, gp, _ = prepare(cfg, "ii")
    r, _ = synthesize(gp, "hinf", cfg.synthesis)
    cl = closed_loop(gp, r.scaled)
    ref = control.ss(cl.A, cl.B, cl.C, cl.D)
    assert hinf_norm(cl)[0] == pytest.approx(control.norm(ref, "inf"), rel=1e-5)
    assert h2_norm(cl) == pytest.approx(control.norm(ref, 2), rel=1e-6)
