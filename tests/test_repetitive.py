"""The plug-in repetitive controller for the periodic milling stroke.

The loop is the shipped 50 Hz 2-DOF design (configs/synth-repetitive-50hz.yaml): its
synthesis and the repetitive design take a few seconds, once per module.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import control
import numpy as np
import pytest
import yaml

from hystctl.cli import main
from hystctl.control.plant import plant_system
from hystctl.control.repetitive import RepetitiveController, RepetitiveSettings, q_filter
from hystctl.control.repetitive_design import design, loop_complementary
from hystctl.errors import ConfigError, SynthesisError
from hystctl.experiments.synth import SynthConfig, run_synth
from hystctl.io.config import load_config
from hystctl.io.controller import read_controller
from hystctl.simulation.learning import learning_metrics
from hystctl.simulation.reference import ReferenceTrajectory
from tests.test_hostile_input import one_line_exit_2

REPO = Path(__file__).resolve().parents[1]
CONFIG = REPO / "configs" / "synth-repetitive-50hz.yaml"


@pytest.fixture(scope="module")
def design_h2():
    cfg = load_config(SynthConfig, CONFIG)
    result = run_synth(cfg, "h2", "ii")
    return cfg, result


def test_q_is_a_zero_phase_low_pass_of_unit_dc_gain() -> None:
    q = q_filter(1000.0, 20000.0, 400)
    assert q.size % 2 == 1 and np.allclose(q, q[::-1])
    assert np.isclose(q.sum(), 1.0)
    rc = RepetitiveController(400, 20000.0, q, np.array([0.5]), 0)
    response = rc.q_response(np.array([0.0, 100.0, 3000.0]))
    assert response[0] == pytest.approx(1.0) and response[1] > 0.95 and abs(response[2]) < 0.05


def test_the_shipped_design_passes_its_check_with_margin(design_h2) -> None:
    cfg, result = design_h2
    rc, check = result.synthesis.controller.repetitive, result.repetitive
    assert rc is not None and rc.period == 400 and rc.reference  # 2dof: to the reference
    assert check.loops == 27  # nominal + 8 plant corners, x 3 actuator gains
    assert check.worst_case <= 1.0 - cfg.repetitive.margin
    # the 60 Hz tone: its path to the error is the feedback's (the notch keeps it out of
    # the learning), so the repetitive part does not amplify it
    assert check.tone_gain == pytest.approx(check.tone_gain_feedback, rel=0.05)
    summary = result.summary()["repetitive"]
    assert summary["samples_per_period"] == 400 and summary["injects"] == "reference"


def test_the_check_refuses_a_gain_that_is_too_high(design_h2) -> None:
    cfg, result = design_h2
    ctrl = result.synthesis.controller
    plant = plant_system(cfg.transducer)
    settings = dataclasses.replace(cfg.repetitive, learning_gain=1.95, learning_filter="lead",
                                   lead_samples=5)
    with pytest.raises(SynthesisError, match=r"max \|Q \(1 - L T\)\|"):
        design(settings, plant, ctrl.system, ctrl.reference)
    # a Q of unit gain leaves no margin where the loop does not respond
    settings = dataclasses.replace(cfg.repetitive, q_gain=1.0, margin=0.05)
    with pytest.raises(SynthesisError, match="margin"):
        design(settings, plant, ctrl.system, ctrl.reference)


def test_synth_refuses_a_violating_design_in_one_line(tmp_path: Path, capsys) -> None:
    data = yaml.safe_load(CONFIG.read_text())
    data["repetitive"]["learning_gain"] = 1.95
    data["repetitive"]["learning_filter"] = "lead"
    data["repetitive"]["lead_samples"] = 5  # a lead scan would try 200 leads
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump(data))
    out = tmp_path / "s.h5"
    err = one_line_exit_2(capsys, ["synth", "--h2", str(bad), "--out", str(out)])
    assert "repetitive: max |Q (1 - L T)|" in err and "learning_gain" in err
    assert not out.exists()


@pytest.mark.parametrize(("key", "value", "word"), [
    ("stroke_frequency", 47.0, "whole number"), ("q_cutoff", 20000.0, "Nyquist"),
    ("learning_gain", 0.0, "(0, 2)"), ("learning_filter", "magic", "adjoint"),
    ("inverse_floor", 0.0, "> 0"), ("learning_guard", -1.0, ">= 0"),
    ("actuator_gain_range", [1.2, 0.8], "low <= high"), ("inject", "side", "reference")])
def test_bad_repetitive_settings_are_refused_by_name(key: str, value, word: str) -> None:
    with pytest.raises(ConfigError, match=f"repetitive.*{key}|{word}"):
        RepetitiveSettings(**{key: value})


def test_the_controller_file_keeps_the_repetitive_part(design_h2, tmp_path: Path) -> None:
    from hystctl.results import synth as synth_result

    cfg, result = design_h2
    path = synth_result.write(tmp_path / "synth.h5", result, cfg)
    back = read_controller(path)
    rc, rb = result.synthesis.controller.repetitive, back.repetitive
    assert np.array_equal(rb.q, rc.q) and np.array_equal(rb.l, rc.l)
    assert (rb.l_start, rb.period, rb.reference) == (rc.l_start, rc.period, rc.reference)
    assert rb.settings == rc.settings
    # python-control still reads the feedback part
    k = control.ss(back.A, back.B, back.C, back.D)
    assert k.ninputs == 1 and k.noutputs == 1


def test_the_learning_converges_as_the_condition_says(design_h2) -> None:
    # The condition's own prediction, on the nominal linear loop: a repeating error at
    # the first harmonic is multiplied by |1 - L T| < 1 each period (Q ~ 1 there).
    cfg, result = design_h2
    ctrl = result.synthesis.controller
    rc = ctrl.repetitive
    f = np.array([50.0, 100.0, 150.0])
    t = loop_complementary(plant_system(cfg.transducer), ctrl.system, rc.rate, f, 1.0,
                           ctrl.reference)
    per_period = np.abs(1.0 - rc.learning(f) * t)
    assert np.all(per_period < 0.85)  # phase filter, g = 0.4: 0.64-0.82 at design time
    # steady state: (1 - q) / |1 - q (1 - L T)|, q = 0.99: 0.03-0.07, over 90 % learned
    assert np.all(rc.error_factor(f, t) < 0.1)


def test_learning_metrics_count_the_periods_to_settle() -> None:
    ref = ReferenceTrajectory(ramp_start=0.1, ramp_end=0.5, milling_start=1.0, end_time=1.2,
                              stroke_frequency=50.0)
    t = np.arange(0.0, 1.2, 1e-4)
    k = np.floor((t - 1.0) / 0.02 + 1e-9)
    e = np.where(t >= 1.0, 1e-6 * np.where(k < 4, 5.0, 1.0), 0.0)  # 5 um, then 1 um
    m = learning_metrics(t, e, ref, 2.0, judge_after_periods=5)
    assert m.periods_to_settle == 5  # periods 1-4 at 5 um, then within 2 um
    assert m.period_max_error_um.size == 9  # the last sample is 1.1999 s: 9 whole periods
    assert m.judged_from == pytest.approx(1.1)


def test_simulate_reports_the_learning_transient(tmp_path: Path, capsys, design_h2) -> None:
    # The real 50 Hz loop at 16 x 16 relays and 1.2 s (10 judged periods after 10 of
    # learning; the shipped config learns 20 and judges 30 at 256 x 256).
    from hystctl.results import synth as synth_result

    cfg, result = design_h2
    rc = dataclasses.replace(result.synthesis.controller.repetitive, judge_after_periods=5)
    res = dataclasses.replace(result, synthesis=dataclasses.replace(
        result.synthesis, controller=dataclasses.replace(result.synthesis.controller,
                                                         repetitive=rc)))
    synth_result.write(tmp_path / "synth-h2-ii.h5", res, cfg)
    sim = yaml.safe_load((REPO / "configs" / "simulate-repetitive-50hz.yaml").read_text())
    sim["reference"]["end_time"] = 1.3
    sim["quadrature"].update({"coercive_points": 16, "interaction_points": 16})
    sim["checks"] = {"halved_step": False, "no_tone": False, "settled": False,
                     "ensemble": "never"}
    sim["controllers"]["results_dir"] = str(tmp_path)
    path = tmp_path / "sim.yaml"
    path.write_text(yaml.safe_dump(sim))
    assert main(["simulate", "case-ii", str(path), "--controller", "h2", "--json",
                 "--out", str(tmp_path / "sim.h5")]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["repetitive"] is True and out["judge_after_periods"] == 5
    assert len(out["period_max_error_um"]) == 15
    peaks = out["period_max_error_um"]
    assert max(peaks[-5:]) < peaks[0]  # it learned
    assert (tmp_path / "sim-learning.png").exists()
    assert out["max_error_um"] == pytest.approx(max(peaks[5:]), rel=1e-9)


def test_fir_response_is_the_direct_sum() -> None:
    # the FFT path (a grid 0..Nyquist of an even n) and the blocked direct sum both
    # equal sum_i l_i e^{j w (s + i)}; round-off only (taps of unit size, 301 of them)
    from hystctl.control.repetitive import fir_response

    taps = np.random.default_rng(26).normal(size=301)
    lags = -150 + np.arange(taps.size)
    for f in (np.linspace(0.0, 10000.0, 4000), np.array([1.0, 59.4, 60.0, 123.4])):
        direct = (taps[None, :] * np.exp(2j * np.pi * f[:, None] / 20000.0
                                         * lags[None, :])).sum(axis=1)
        assert np.max(np.abs(fir_response(taps, -150, f, 20000.0) - direct)) < 1e-9


def test_the_check_sees_the_narrow_violation_next_to_the_notch(design_h2) -> None:
    # The setting before the check was made exact (learning gain 0.5, +-150 taps), with
    # Q's gain at 1: next to the 60 Hz notch the notch turns L T's phase past 90 degrees
    # over about 1 Hz, between the 2.5 Hz points of the old 4000-point grid (0.998 there,
    # 0.988 with Q's gain at 0.99; the condition is 1.006 at 60 Hz on an AVX2 machine).  The check
    # refines its largest values and refuses it; a 1 mHz direct evaluation over 55-65 Hz
    # (the independent reference) agrees with what it reports.  (With Q's gain at 0.99
    # the peak was 1.004 on an earlier machine and 0.9955 on an AVX2 one: the narrow
    # peak moves by about 1 % with the machine's round-off in the H2 controller's
    # response, so the setting keeps its violation clear of that.)
    cfg, result = design_h2
    ctrl = result.synthesis.controller
    plant = plant_system(cfg.transducer)
    settings = dataclasses.replace(cfg.repetitive, learning_gain=0.5, learning_taps=150,
                                   q_gain=1.0)
    with pytest.raises(SynthesisError, match=r"= 1\.0[0-2]\d at (59|60) Hz"):
        design(settings, plant, ctrl.system, ctrl.reference)
    rc, _ = design(dataclasses.replace(settings, margin=0.0, q_gain=0.9), plant,
                   ctrl.system, ctrl.reference)
    f = np.linspace(55.0, 65.0, 10001)
    from hystctl.control.repetitive_design import _loops

    fine = max(float(np.max(rc.condition(f, t)))
               for t in _loops(plant, ctrl.system, settings, f, ctrl.reference))
    assert rc.worst_case == pytest.approx(fine, abs=1e-3)


# The preview inverse on the 1 Hz robust feedforward loop (configs/synth-repetitive-1hz.yaml):
# Q cut-off 100 Hz, g = 0.5, floor 0.01, +-4000 taps (0.2 s of the 1 s period), no
# learning within 12 Hz of the tone, the design measured in CHANGELOG.md.
PREVIEW = {"learning_filter": "preview_inverse", "q_cutoff": 100.0, "learning_gain": 0.5,
           "inverse_floor": 0.01, "learning_taps": 4000, "learning_guard": 12.0}


@pytest.fixture(scope="module")
def loop_1hz():
    cfg = load_config(SynthConfig, REPO / "configs" / "synth-repetitive-1hz.yaml")
    off = dataclasses.replace(cfg, repetitive=dataclasses.replace(cfg.repetitive,
                                                                  enabled=False))
    ctrl = run_synth(off, "h2", "ii").synthesis.controller
    return cfg, plant_system(cfg.transducer), ctrl


def test_the_preview_inverse_inverts_the_nominal_loop(loop_1hz) -> None:
    from hystctl.control.repetitive import biquad_response

    cfg, plant, ctrl = loop_1hz
    settings = dataclasses.replace(cfg.repetitive, **PREVIEW)
    rc, check = design(settings, plant, ctrl.system, ctrl.reference)
    assert check.worst_case <= 1.0 - settings.margin and rc.l.size == 8001
    assert check.tone_gain == pytest.approx(check.tone_gain_feedback, rel=1e-3)
    # at the harmonics below the Q cut-off, L T is the regularized target
    # g |T|^2 / (|T|^2 + floor^2) (~ g where |T| >> floor).  The Hann-windowed FIR
    # smooths it over its main lobe, 2 rate / (2 M + 1) = 5 Hz: within 5 Hz of the guard
    # band's edges (43-48, 72-77 Hz) and below T's 5 Hz peak, where its phase turns,
    # it is off by up to 0.25 (measured 0.13 at 1-4 Hz, 0.17 / 0.24 at the edges).
    # Elsewhere 0.02: the measured largest deviation is 0.012.
    f = np.arange(1.0, 101.0)
    t = loop_complementary(plant, ctrl.system, rc.rate, f)
    tn = t * biquad_response(rc.notch, f, rc.rate)
    target = 0.5 * np.abs(tn) ** 2 / (np.abs(tn) ** 2 + 0.01 ** 2)
    kept = (f >= 5.0) & (np.abs(f - 60.0) >= 12.0 + 5.0)
    assert np.max(np.abs(rc.learning(f) * t - target)[kept]) < 0.02
    assert np.max(np.abs(1.0 - rc.learning(f) * t)[kept]) < 0.5 + 0.02
    # the first harmonics are learned too, a little slower
    assert np.max(np.abs(1.0 - rc.learning(f) * t)[f < 5.0]) < 0.6


def test_the_check_refuses_a_gain_too_high_for_the_preview_inverse(loop_1hz) -> None:
    # L T ~ g on the nominal loop, but the perturbed loops' T differs from the nominal
    # by up to 1.8 x in magnitude: g = 1.9 makes |1 - L T| ~ 1.9 there (measured 1.94
    # at 43 Hz); g = 0.5 passes (test above)
    cfg, plant, ctrl = loop_1hz
    settings = dataclasses.replace(cfg.repetitive, **{**PREVIEW, "learning_gain": 1.9})
    with pytest.raises(SynthesisError, match=r"max \|Q \(1 - L T\)\| = 1\.\d+ at \d+ Hz"):
        design(settings, plant, ctrl.system, ctrl.reference)


def test_the_1hz_mismatch_peak_is_the_quadratures_relay_staircase(loop_1hz) -> None:
    # Why configs/simulate-repetitive-1hz.yaml integrates (14) on 256 x 256 relays: at
    # 64 x 64 one relay jump is ~1 % of the stroke in M, and a mismatched rod's relays
    # switch where the nominal inverse's do not, a staircase of ~1 um steps that neither
    # the feedback nor the learning can follow.  Draw 137 of the shipped study's seed
    # (20240), the worst of its 200 at 64 x 64, with the shipped 1 Hz H2 design judged
    # after 2 learning periods on a 5 s horizon (the shipped study: 8 learning, 13 s):
    # measured 2.19 um at 64 x 64 and 0.39 um at 256 x 256 (2026-12-24; the 13 s run
    # gives 2.18 / 0.35 um, and 0.25 um at 512 x 512).  The bounds, 1.8 and 0.6 um, sit
    # between the two with room for the relay jitter of the periods (~0.1 um).
    from hystctl.experiments.simulate import SimulateConfig, run_simulation
    from hystctl.experiments.study import StudyConfig, perturbed_parameters

    cfg, plant, ctrl = loop_1hz
    rc, _ = design(cfg.repetitive, plant, ctrl.system, ctrl.reference)
    ctrl = dataclasses.replace(ctrl, repetitive=dataclasses.replace(rc, judge_after_periods=2))
    sim = load_config(SimulateConfig, REPO / "configs" / "simulate-repetitive-1hz.yaml")
    study = load_config(StudyConfig, REPO / "configs" / "study-repetitive-1hz.yaml")
    rod = dataclasses.replace(sim.material,
                              **perturbed_parameters(sim.material, study.mismatch)[137])
    peaks = {}
    for points in (64, 256):
        run = dataclasses.replace(
            sim, reference=dataclasses.replace(sim.reference, end_time=5.0),
            quadrature=dataclasses.replace(sim.quadrature, coercive_points=points,
                                           interaction_points=points))
        peaks[points] = run_simulation(run, "case-ii", ctrl, material=rod).metrics.max_error_um
    assert sim.quadrature.coercive_points == sim.quadrature.interaction_points == 256
    assert peaks[64] > 1.8 and peaks[256] < 0.6


def test_the_report_has_a_row_per_structure_with_and_without_the_repetitive_part() -> None:
    # The records are made up (the report only formats them): each structure's row says
    # whether it has the repetitive part, its judged and settled peaks, the periods to
    # settle (only with the part: a loop without it does not learn) and the mismatch
    # fraction; the 1 Hz rows also give the 95th percentile and the seed.
    from hystctl.experiments.report import repetitive_section

    conv = {"measured": True, "relative_change": 0.01, "threshold": 0.05}

    def sim(peak: float, settle: int | None) -> dict:
        return {"metrics": {"max_error_um": peak}, "settled": {"max_error_um": peak * 0.9},
                "convergence": conv,
                "learning": None if settle is None else {"periods_to_settle": settle}}

    def study(frac: float, p95: float) -> dict:
        return {"fraction_meeting_tolerance": frac, "p95_max_error_um": p95, "seed": 20240}

    rep = {"sims": {("case-ii", "h2"): sim(0.27, 2)},
           "mismatch": {("50 Hz", "ii", "h2"): study(1.0, 1.03),
                        ("1 Hz", "ii", "h2"): study(1.0, 0.61)},
           "mismatch_off": {("1 Hz", "ii", "h2"): study(0.99, 0.95)},
           "sims_1hz": {("case-ii", "h2"): sim(0.21, 1)},
           "sims_1hz_off": {("case-ii", "h2"): sim(0.33, None)}}
    two_dof = {("case-ii", "h2"): sim(1.9, None)}
    lines = repetitive_section(rep, two_dof, {"mismatch": {"summary": study(0.18, 5.0)}}, {})
    rows = [line for line in lines if line.startswith("| 2dof") or line.startswith("| feed")]
    assert rows == [
        "| 2dof, 50 Hz | no | case-ii | h2 | 1.90 | 1.71 | - | yes | 18 % |",
        "| 2dof, 50 Hz | yes | case-ii | h2 | 0.27 | 0.24 | 2 | yes | 100 % |",
        "| feedforward (robust), 1 Hz | no | case-ii | h2 | 0.33 | 0.30 | - | yes | "
        "99 % (95th percentile 0.95 um, seed 20240) |",
        "| feedforward (robust), 1 Hz | yes | case-ii | h2 | 0.21 | 0.19 | 1 | yes | "
        "100 % (95th percentile 0.61 um, seed 20240) |"]


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["h2", "hinf"])
def test_the_judged_peak_converges_as_the_control_rate_rises(design_h2, kind: str) -> None:
    # Sampled-data honesty (issue 26): the continuous feedback does not know the ZOH, so
    # the 20 kHz loop need not be its limit; the repetitive part is re-designed at each
    # rate (repetitive_design.at_rate, N = rate / 50 Hz).  The shipped 50 Hz case ii loop
    # (configs/simulate-repetitive-50hz.yaml, no checks), H2: judged peaks measured
    # 0.2669 / 0.2671 / 0.2669 um at 20 / 40 / 80 kHz, H-infinity 0.3082 / 0.3087 /
    # 0.3072 um (2026-12-24): within 0.5 %.  The bound: every rate within 2 % of the
    # 80 kHz peak (the issue's 5 % convergence threshold, with room for relay jitter).
    from hystctl.experiments.simulate import SimulateConfig, run_simulation

    cfg, result = design_h2
    if kind != "h2":
        result = run_synth(cfg, kind, "ii")
    ctrl = result.synthesis.controller
    sim = load_config(SimulateConfig, REPO / "configs" / "simulate-repetitive-50hz.yaml")
    peaks = []
    for rate in (20000.0, 40000.0, 80000.0):
        run = dataclasses.replace(sim, loop=dataclasses.replace(sim.loop, control_rate=rate))
        peaks.append(run_simulation(run, "case-ii", ctrl).metrics.max_error_um)
    assert np.all(np.abs(np.array(peaks) / peaks[-1] - 1.0) < 0.02)
