"""H2 / H-infinity synthesis: certificates, slycot cross-check, eps_e independence."""

from __future__ import annotations

import numpy as np
import pytest
import slycot
from hypothesis import given, settings
from hypothesis import strategies as st

from hystctl.control.statespace import freqresp_of, grid_peak, h2_norm, hinf_norm, ss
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
    # modal norm of the closed loop up to the Riccati solutions' accuracy.  Measured with
    # the default weights: 1.7e-5 relative (the modal norm itself agrees with
    # python-control's norm to 1e-9 at eps_e = 1e-3 and with a 2e5-point frequency
    # integral to 3e-7; the trace formula carries X2's error, cond(U11) ~ 2.5e4), so 1e-4.
    r = designs["h2"]
    assert r.analysis.h2_norm == pytest.approx(r.synthesis.h2_cost, rel=1e-4)


def test_hinf_gamma_against_frequencywise_bound(designs) -> None:
    # Independent lower bound: for the r channel, at each f no controller beats
    # |W_r| sqrt(a c / (a + c)), a = |W_e|^2, c = |W_u / P|^2 (minimize over S, with
    # K S = (1 - S) / P).  The bisection (rel_tol 1e-3) must land just above it.
    r = designs["hinf"]
    f = np.linspace(0.55, 0.75, 4001)
    a = np.abs(freqresp_of(r.weights.W_e, f)[:, 0, 0]) ** 2
    c = (r.weights.W_u / np.abs(PAPER_TRANSDUCER.frequency_response(f))) ** 2
    bound = (np.abs(freqresp_of(r.weights.W_r, f)[:, 0, 0]) * np.sqrt(a * c / (a + c))).max()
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
    # At eps_e = 1e-3 the full filter Riccati equation is regular but ill-conditioned (its
    # Hamiltonian has eigenvalues +-eps_e).  The structural Y = blkdiag(Y11, 0) is the
    # exact optimum, so it must reach a closed-loop H2 norm no larger than the full solve's
    # (up to that solve's conditioning) and nearly the same |S|.  Measured with the
    # default weights: 0.3352464 (structural; python-control's norm agrees) vs 0.3352994
    # (full; SLICOT sb10hd gives the same 0.3352994), 1.6e-4 apart, hence rel 1e-3.  The
    # full solve is ill-conditioned, so where it lands moves with the plant realization's
    # round-off: in the canonical-sign basis it gave 0.3352462, 1.5e-6 *below* the
    # structural one, hence "no larger" to 1e-5.  The norm is flat at the optimum, so the
    # full solve's |S(1 Hz)| is 6 % off (0.00772 vs 0.00726; 60 Hz: 4e-5), hence 10 %.
    cfg = vary(SynthConfig(), "weights.error.pole", 1e-3)
    _, gp, _ = prepare(cfg, "ii")
    a, _ = synthesize(gp, "h2", SynthesisSettings(filter_treatment="structural"))
    b, _ = synthesize(gp, "h2", SynthesisSettings(filter_treatment="full"))
    na, nb = closed_loop_norms(gp, a.scaled)[0], closed_loop_norms(gp, b.scaled)[0]
    assert na <= nb * (1 + 1e-5) and na == pytest.approx(nb, rel=1e-3)
    f = np.array([1.0, 60.0])
    P = PAPER_TRANSDUCER.frequency_response(f)
    Sa = np.abs(1 / (1 + P * a.controller.frequency_response(f)[:, 0, 0]))
    Sb = np.abs(1 / (1 + P * b.controller.frequency_response(f)[:, 0, 0]))
    np.testing.assert_allclose(Sa, Sb, rtol=1e-1)


def test_full_filter_riccati_is_singular_at_paper_eps() -> None:
    # The one-line reason (synthesis module doc): J2 has eigenvalues +-eps_e; at 1e-8
    # they are below the dom(Ric) tolerance, so the unstructured solve is refused.
    _, gp, _ = prepare(SynthConfig(), "ii")
    with pytest.raises(SynthesisError, match="imaginary axis"):
        synthesize(gp, "h2", SynthesisSettings(filter_treatment="full"))


@pytest.fixture(scope="module")
def slycot_problem():
    """eps_e = 1e-3 (where slycot's sb10ad / sb10fd / sb10hd run), case ii, our H2 and Hinf."""
    cfg = vary(SynthConfig(), "weights.error.pole", 1e-3)
    _, gp, _ = prepare(cfg, "ii")
    h2, _ = synthesize(gp, "h2", cfg.synthesis)
    hinf, _ = synthesize(gp, "hinf", cfg.synthesis)
    return gp, h2, hinf


def test_cross_check_slycot_h2(slycot_problem) -> None:
    # Independent tool: SLICOT sb10hd's H2 controller must give the same closed-loop H2
    # norm as ours (the 1 % bar; measured 1.6e-4 apart, see
    # test_structural_equals_full_filter_riccati).
    gp, h2, _ = slycot_problem
    G = gp.system()
    Ak, Bk, Ck, Dk, _ = slycot.sb10hd(G.nstates, 5, 3, 1, 1, G.A, G.B, G.C, G.D)
    ref_h2 = h2_norm(closed_loop(gp, ss(Ak, Bk, Ck, Dk)))
    assert closed_loop_norms(gp, h2.scaled)[0] == pytest.approx(ref_h2, rel=1e-2)


def test_cross_check_slycot_hinf_gamma(slycot_problem) -> None:
    # SLICOT sb10ad (job=1: bisection, gtol 1e-4, from gamma 10) returns its optimal gamma.
    # Measured: 0.23331 against our gamma_opt 0.23384, 0.23 % apart.  (An earlier note here
    # and in the README said sb10ad returns 0.158; re-running this exact call gives
    # 0.23331.)  Tolerance 1 %: the bar; it is ~10x our bisection's rel_tol 1e-3
    # plus sb10ad's gtol 1e-4, and sb10ad's estimate itself sits 0.2 % below the norm its
    # own controller achieves (0.23383), so a tighter bar would test sb10ad's rounding.
    gp, _, hinf = slycot_problem
    G = gp.system()
    out = slycot.sb10ad(G.nstates, 5, 3, 1, 1, 10.0, G.A, G.B, G.C, G.D, job=1, gtol=1e-4)
    assert hinf.gamma_opt == pytest.approx(out[0], rel=1e-2)
    # Our bracket is a certificate: gamma_lo was refused, so *no* controller may reach a
    # closed-loop norm below it -- sb10ad's controller included.
    achieved = hinf_norm(closed_loop(gp, ss(*out[1:5])))[0]
    assert hinf.gamma_lo <= achieved * (1 + 1e-6)


def test_cross_check_slycot_sb10fd_bracket(slycot_problem) -> None:
    # SLICOT sb10fd builds the central controller at a given gamma.  0.5 % above our
    # gamma_opt it must succeed and its closed loop must be stable with norm <= that gamma;
    # 0.5 % below, no controller can reach that gamma.  sb10fd does not reliably detect
    # infeasibility near the optimum (measured with gamma_opt 0.23384: it refuses at
    # 0.99x, "X-Riccati not solved", but at 0.995x returns a controller reaching only
    # 0.23383 > 0.23267; with gamma_opt 0.23392 it refused at 0.995x and accepted 0.99x),
    # so below the optimum we accept either a refusal or a controller that misses it.
    # +-0.5 %: 5x our rel_tol 1e-3.
    gp, _, hinf = slycot_problem
    G = gp.system()
    g_hi = 1.005 * hinf.gamma_opt
    Ak, Bk, Ck, Dk = slycot.sb10fd(G.nstates, 5, 3, 1, 1, g_hi, G.A, G.B, G.C, G.D)[:4]
    cl = closed_loop(gp, ss(Ak, Bk, Ck, Dk))
    assert np.max(np.linalg.eigvals(cl.A).real) < 0
    assert hinf_norm(cl)[0] <= g_hi
    g_lo = 0.995 * hinf.gamma_opt
    try:
        Ak, Bk, Ck, Dk = slycot.sb10fd(G.nstates, 5, 3, 1, 1, g_lo, G.A, G.B, G.C, G.D)[:4]
    except slycot.exceptions.SlycotArithmeticError:
        return
    assert hinf_norm(closed_loop(gp, ss(Ak, Bk, Ck, Dk)))[0] > g_lo


def test_infeasible_gamma_range_is_bounded() -> None:
    _, gp, _ = prepare(SynthConfig(), "ii")
    with pytest.raises(SynthesisError, match="infeasible gamma range.*gamma_max"):
        synthesize(gp, "hinf", SynthesisSettings(gamma_max=0.1))


_GAIN_FACTOR = st.floats(-0.5, 0.5).map(lambda x: 10.0 ** x)  # x0.32 ... x3.2, log-uniform


@pytest.mark.parametrize("case", ["ii", "iii"])
@settings(max_examples=6, derandomize=True, deadline=None, database=None)
@given(kr=_GAIN_FACTOR, ke=_GAIN_FACTOR, ks=_GAIN_FACTOR, kd=_GAIN_FACTOR, kn=_GAIN_FACTOR)
def test_hinf_norm_below_gamma_for_perturbed_weights(case: str, kr: float, ke: float,
                                                     ks: float, kd: float, kn: float) -> None:
    # Property (Theorem 2): whatever the weights -- the gains of W_r, W_e, W_s, W_d (the
    # case's) and W_n scaled by x0.32 ... x3.2 -- the synthesized closed loop is stable and
    # ||T||_inf <= the reported gamma, judged two independent ways:
    #   * the Hamiltonian norm routine, an upper estimate within 2 * rel_tol = 2e-6 of the
    #     true norm, hence gamma * (1 + 2e-6);
    #   * a dense grid (2e4 log points over 1e-2 ... 1e4 Hz plus 201 points around the
    #     routine's peak), a lower bound of the norm, so only rounding of the responses is
    #     allowed: gamma * (1 + 1e-9).
    # The controller is built 1 % (backoff) above gamma_opt, so both have room to fail
    # only if the synthesis is wrong.  Seeded (derandomize): 6 examples per case, ~5 s.
    base = SynthConfig()
    w = base.weights
    d = "disturbance_ii" if case == "ii" else "disturbance_iii"
    cfg = vary(base, "weights.reference.gain", w.reference.gain * kr)
    cfg = vary(cfg, "weights.error.gain", w.error.gain * ke)
    cfg = vary(cfg, "weights.sensor_tone.gain", w.sensor_tone.gain * ks)
    cfg = vary(cfg, f"weights.{d}.gain", getattr(w, d).gain * kd)
    cfg = vary(cfg, "weights.sensor_noise.gain", w.sensor_noise.gain * kn)
    _, gp, _ = prepare(cfg, case)
    r, _ = synthesize(gp, "hinf", cfg.synthesis)
    cl = closed_loop(gp, r.scaled)
    assert np.max(np.linalg.eigvals(cl.A).real) < 0
    hinf, f_peak = hinf_norm(cl)
    assert hinf <= r.gamma * (1 + 2e-6)
    grid = np.concatenate([np.logspace(-2, 4, 20000),
                           np.linspace(0.98 * f_peak, 1.02 * f_peak + 1e-9, 201)])
    peak, _ = grid_peak(cl, grid)
    assert peak <= r.gamma * (1 + 1e-9)
    assert peak <= hinf * (1 + 1e-9)  # the grid never beats the norm routine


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


@pytest.fixture(scope="module")
def designs_iii():
    cfg = SynthConfig()
    return {k: run_synth(cfg, k, "iii") for k in ("h2", "hinf")}


def _python_control_loop(r):
    import control

    K = r.synthesis.controller
    P = control.ss(*PAPER_TRANSDUCER.state_space())
    return P, control.ss(K.A, K.B, K.C, K.D)


@pytest.mark.parametrize("case", ["ii", "iii"])
def test_default_designs_are_robust_and_sampleable(case, designs, designs_iii) -> None:
    # Robustness rules for every default design (docs/weights.md, "W_n and robustness"),
    # judged by python-control as the independent tool:
    #   * phase margin >= 30 deg from control.margin on the loop P K built from the
    #     controller matrices (ours must agree to 0.5 deg: grid interpolation);
    #   * max |S| <= 6 dB on a dense grid;
    #   * the loop with P and K ZOH-sampled at 20 kHz (the simulation's control rate,
    #     control.sample_system) is stable, its max |S| <= 6 dB, and our own sampled
    #     radius agrees with control's poles (1 - rho to 1e-3: both are eigenvalues of
    #     the same 36-37 state matrix, rho ~ 1 - 2e-5 from the slow W_r mode).
    import warnings

    import control

    for kind, r in (designs if case == "ii" else designs_iii).items():
        a = r.analysis
        P, K = _python_control_loop(r)
        with warnings.catch_warnings():
            # python-control warns that the -eps_e controller pole is "close to" the axis
            warnings.simplefilter("ignore")
            _, pm, _, wcp = control.margin(P * K)
            dt = 1.0 / a.sample_rate
            Pd, Kd = control.sample_system(P, dt, "zoh"), control.sample_system(K, dt, "zoh")
            cl = control.feedback(Pd * Kd, 1)
            rho = float(np.max(np.abs(cl.poles())))
            f = np.logspace(-1, np.log10(0.49 * a.sample_rate), 3000)
            Lz = (Pd * Kd)(np.exp(2j * np.pi * f * dt))
        assert pm >= 30.0, (case, kind, pm)
        assert a.margins["phase_margin_deg"] == pytest.approx(pm, abs=0.5)
        assert a.max_S_db <= 6.0, (case, kind, a.max_S_db)
        assert rho < 1.0, (case, kind, rho)
        assert 1 - a.sampled_radius == pytest.approx(1 - rho, rel=1e-3)
        sampled_peak_db = 20 * np.log10(np.abs(1 / (1 + Lz)).max())
        assert sampled_peak_db <= 6.0, (case, kind, sampled_peak_db)
        assert a.sampled_max_S_db == pytest.approx(sampled_peak_db, abs=0.2)
        # delay margin: at least 20 control samples (PM / crossover, control's numbers)
        assert np.radians(pm) / wcp >= 20 * dt


def test_case_ii_shape_kept(designs) -> None:
    # Figures 18 / 22: a strong dip at 1 Hz (|S| <~ 0.01) and below 1 at 60 Hz.
    for kind, r in designs.items():
        assert r.analysis.S_1hz < 0.01 and r.analysis.S_60hz < 1.0, kind


def test_50hz_needs_error_weight_gain() -> None:
    # The 3000 rpm variant.  r-channel pointwise optimum (same argument as the gamma
    # bound above): min over S of |W_e S|^2 + |W_u (1 - S) / P|^2 gives
    # |S| = 1 / (1 + |W_e P / W_u|^2), independent of the W_r gain.  With the paper's W_e
    # that is 0.944 at 50 Hz and the synthesized H2 design must sit within 2 % of it;
    # with gamma_e x50 (9e7) the bound is 0.0067 and the design must reach < 0.02 while
    # keeping PM >= 30 deg, max |S| <= 6 dB and a stable 20 kHz sampled loop.
    f = np.array([50.0])
    P = PAPER_TRANSDUCER.frequency_response(f)
    base = vary(SynthConfig(), "weights.reference.center", 50.0)
    for gain, check in ((1.8e6, "bound"), (9.0e7, "robust")):
        cfg = vary(base, "weights.error.gain", gain)
        r = run_synth(cfg, "h2", "ii")
        We = freqresp_of(r.weights.W_e, f)[0, 0, 0]
        bound = float(1 / (1 + abs(We * P[0] / r.weights.W_u) ** 2))
        S50 = float(np.abs(1 / (1 + P * r.synthesis.controller.frequency_response(f)[:, 0, 0]))[0])
        a = r.analysis
        if check == "bound":
            assert bound == pytest.approx(0.944, abs=1e-3)
            assert S50 == pytest.approx(bound, rel=2e-2)
        else:
            assert S50 < 0.02 and bound < S50
            assert a.margins["phase_margin_deg"] >= 30 and a.max_S_db <= 6.0
            assert a.sampled_radius < 1.0 and a.sampled_max_S_db <= 6.0


@pytest.mark.parametrize("case", ["ii", "iii"])
def test_disturbance_sensitivity_against_python_control(case, designs, designs_iii) -> None:
    # S_d = (I + P K)^-1 P (35), recomputed independently: python-control's feedback(P, K)
    # from the stored controller matrices, evaluated on the same grid points (so the only
    # difference is rounding: 1e-6 dB).  max |S_d| / |P| over 0-350 Hz is the number the
    # paper calls "strong attenuation throughout [0, 350 Hz]"; here it is positive
    # (amplification of up to a few dB just below the 60 Hz notch), and the new key says so
    # under its right name; the old key carries the same value.
    import warnings

    import control

    for _kind, r in (designs if case == "ii" else designs_iii).items():
        a = r.analysis
        P, K = _python_control_loop(r)
        f = a.frequency
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            Sd = control.feedback(P, K)(2j * np.pi * f)
        ratio = np.abs(Sd) / np.abs(P(2j * np.pi * f))
        band = f <= 350.0
        k = int(np.argmax(ratio[band]))
        assert a.max_Sd_over_P_0_350_db == pytest.approx(20 * np.log10(ratio[band][k]), abs=1e-6)
        assert a.Sd_attenuation_0_350_db == a.max_Sd_over_P_0_350_db
        assert a.Sd_over_P_peak_hz == f[band][k]
        assert a.max_Sd_0_350_db == pytest.approx(20 * np.log10(np.abs(Sd[band]).max()), abs=1e-6)
        # attenuated (|S_d| < |P|) on the whole grid below the reported crossing, not above
        below = f < a.Sd_attenuated_below_hz
        assert np.all(ratio[below] < 1.0) and ratio[np.argmax(~below)] >= 1.0 - 1e-9


@pytest.mark.parametrize("case", ["ii", "iii"])
def test_both_gain_margins_bound_the_stable_gain_range(case, designs, designs_iii) -> None:
    # The controllers are open-loop unstable, so the loop is stable only for a band of
    # gains k K: both ends must be reported.  Independent check: eigenvalues of the
    # physical loop (P, k K) just inside (stable) and just outside (unstable) each margin.
    # 0.2 dB: the margins are interpolated on the 2000-point log grid (0.3 % steps), whose
    # error is far below that; measured margins, e.g. case ii H2: -13.4 dB (2.5 Hz) and
    # +40.3 dB (1.33 kHz), agree with the eigenvalue scan to its 0.1 dB step.
    import dataclasses

    from hystctl.control.analysis import physical_loop

    for kind, r in (designs if case == "ii" else designs_iii).items():
        m = r.analysis.margins
        lo, hi = m["gain_margin_lower_db"], m["gain_margin_upper_db"]
        assert lo < 0 < hi and np.isfinite(lo) and np.isfinite(hi), (kind, m)
        assert m["gain_margin_db"] in (lo, hi) and abs(m["gain_margin_db"]) == min(-lo, hi)
        K = r.synthesis.controller

        def stable(db: float, K=K) -> bool:
            k = 10.0 ** (db / 20.0)
            ev = np.linalg.eigvals(physical_loop(PAPER_TRANSDUCER,
                                                 dataclasses.replace(K, system=k * K.system)).A)
            ev = ev[np.abs(ev) > 1e-6]  # the -eps_e W_e mode, not moved by the gain
            return bool(ev.real.max() < 0)

        assert stable(lo + 0.2) and stable(hi - 0.2) and stable(0.0), kind
        assert not stable(lo - 0.2) and not stable(hi + 0.2), kind
