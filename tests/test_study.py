"""``hystctl study``: the Monte Carlo, Delta-H and bias studies on cheap settings.

Cheap settings: 16 x 16 quadrature, a 5 Hz stroke over 0.6 s, and the PI controller of
tests/test_closed_loop.py.  The 50 Hz study (8 syntheses from configs/synth-50hz.yaml)
runs in ``test_milling_50hz_study_with_its_syntheses`` (marked slow).
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from hystctl.cli import main
from hystctl.experiments import study as st
from hystctl.experiments.simulate import RunChecks, SimulateConfig
from hystctl.io.hdf5 import read_result
from hystctl.models.parameters import TERFENOL_D, QuadratureSettings
from hystctl.simulation.reference import ReferenceTrajectory
from tests.test_cli_simulate import SHORT, write_config, write_pi
from tests.test_closed_loop import pi_controller

SIM = dataclasses.replace(
    SimulateConfig(),
    reference=ReferenceTrajectory(**SHORT["reference"]),
    quadrature=QuadratureSettings(coercive_points=16, interaction_points=16),
    checks=RunChecks(ensemble_members=4, settle_max_periods=12, settle_window=4),
)


def _controller():
    k = pi_controller()
    from hystctl.control.controller import Controller

    return Controller.from_matrices(A=k.A, B=k.B, C=k.C, D=k.D, kind="h2", gamma=1.0)


def test_mismatch_draws_are_seeded_and_within_the_spread() -> None:
    study = st.MismatchStudy(draws=20, spread=0.1, seed=7)
    a = st.perturbed_parameters(TERFENOL_D, study)
    b = st.perturbed_parameters(TERFENOL_D, study)
    assert a == b  # seeded
    factors = np.array([[d[k] / getattr(TERFENOL_D, k) for k in study.parameters] for d in a])
    assert factors.min() >= 0.9 and factors.max() <= 1.1
    assert len({tuple(f) for f in factors}) == 20


def test_mismatch_summary_matches_its_rows() -> None:
    cfg = st.StudyConfig(mismatch=st.MismatchStudy(draws=4, end_time=0.6))
    res = st.run_mismatch(cfg, SIM, _controller())
    peaks = np.array([r["max_error_um"] for r in res.rows])
    assert res.summary["median_max_error_um"] == pytest.approx(np.median(peaks))
    assert res.summary["fraction_meeting_tolerance"] == pytest.approx(
        np.mean([p <= 2.0 for p in peaks]))
    # A perturbed rod differs from the nominal one, so its error differs too.
    assert not np.allclose(peaks, res.summary["nominal_max_error_um"])


def test_delta_h_cost_falls_as_the_step_grows() -> None:
    # Fewer forward evaluations per sample with a larger Delta-H is the trade Section 2.2
    # describes; the count is deterministic (timings are not, so they are not compared).
    cfg = st.StudyConfig(delta_h=st.DeltaHStudy(field_steps=(5.0, 500.0)))
    res = st.run_delta_h(cfg, SIM, _controller())
    evals = [r["evaluations_per_sample"] for r in res.rows]
    assert evals[0] > 5 * evals[1]
    assert [r["inverse"] for r in res.rows] == ["algorithm1", "algorithm1", "exact"]
    assert all(r["inverse_us_per_sample"] > 0 for r in res.rows)


def test_bias_rows_carry_the_bias_point() -> None:
    cfg = st.StudyConfig(bias=st.BiasStudy(bias_fields=(0.0, 1.0e4), cases=("case-iii",)))
    res = st.run_bias(cfg, SIM, {"iii": _controller()})
    assert [r["bias_field_A_per_m"] for r in res.rows] == [0.0, 1.0e4]
    # M_0 on the initial curve: 0 at H_0 = 0 for the symmetric demagnetized rod, > 0 above.
    assert res.rows[0]["bias_magnetization_A_per_m"] == pytest.approx(0.0, abs=1e-6)
    assert res.rows[1]["bias_magnetization_A_per_m"] > 5e4
    assert res.rows[0]["scale_factor"] != res.rows[1]["scale_factor"]


def test_stroke_study_runs_both_readings_and_reports_them() -> None:
    # The amplitude reading doubles the stroke (2e-4 m peak-to-peak about 1e-4 m), so max
    # |r| doubles and the tone's share halves (5 % -> 2.5 %); with the same linear PI loop
    # a larger stroke gives a larger error.  Every run carries its halved-step check.
    from hystctl.experiments.report import build_report

    k = _controller()
    ctrls = {(kind, d): k for kind in ("h2", "hinf") for d in ("ii", "iii")}
    res = st.run_stroke(st.StudyConfig(), SIM, ctrls)
    assert len(res.rows) == 12 and {r["reading"] for r in res.rows} == {"peak-to-peak",
                                                                           "amplitude"}
    by = {(r["reading"], r["case"], r["controller"]): r for r in res.rows}
    for case in ("case-i", "case-ii", "case-iii"):
        p2p, amp = by[("peak-to-peak", case, "h2")], by[("amplitude", case, "h2")]
        assert amp["max_abs_r_m"] == pytest.approx(2 * p2p["max_abs_r_m"])
        assert p2p["noise_to_magnitude"] == pytest.approx(0.05)
        assert amp["max_error_um"] > p2p["max_error_um"]
        assert np.isfinite(amp["halved_step_change"])
    text = build_report({}, {"stroke": {"rows": res.rows, "summary": res.summary}},
                        make_all_seconds=None, bench=None, config_notes={})
    assert "## Reading of the reference magnitude" in text
    assert f"{res.summary['passing_amplitude']} of 6 runs pass 2 um under the amplitude" in text


def test_scale_factor_study_holds_the_bias_and_scales_kappa() -> None:
    # kappa = factor x the chord slope, at the same H_0 (unlike the bias study); the
    # factor-1 row is the plain case iii run, and a different kappa changes the error.
    from hystctl.experiments.report import build_report

    cfg = st.StudyConfig(scale_factor=st.ScaleFactorStudy(factors=(0.8, 1.0, 1.2)))
    res = st.run_scale_factor(cfg, SIM, {"h2": _controller()})
    kappa0 = res.summary["nominal_scale_factor"]
    assert [r["scale_factor"] / kappa0 for r in res.rows] == pytest.approx([0.8, 1.0, 1.2])
    plain = st.run_simulation(SIM, "case-iii", _controller())
    assert kappa0 == pytest.approx(plain.scale_factor)
    assert res.rows[1]["max_error_um"] == pytest.approx(plain.metrics.max_error_um)
    peaks = [r["max_error_um"] for r in res.rows]
    assert len({round(p, 6) for p in peaks}) == 3
    text = build_report({}, {"scale-factor": {"rows": res.rows, "summary": res.summary}},
                        make_all_seconds=None, bench=None, config_notes={})
    first = res.rows[0]  # the summary line quotes the ensemble median of a non-converged run
    quoted = first["ensemble_max_median_um"] if "ensemble_n" in first else peaks[0]
    assert "## Scale factor kappa" in text and f"{quoted:.2f} um at x0.8" in text


def test_study_cli_writes_table_and_figure(tmp_path: Path,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    sim = write_config(tmp_path)
    write_pi(tmp_path / "synth-h2-ii.h5")
    cfg = tmp_path / "study.yaml"
    cfg.write_text(yaml.safe_dump({"simulate_config": str(sim),
                                   "mismatch": {"draws": 3, "end_time": 0.6}}))
    assert main(["study", "mismatch", str(cfg), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["draws"] == 3 and len(summary["rows"]) == 3
    tree = read_result(tmp_path / "study-mismatch.h5")
    assert tree["rows"]["max_error_um"].shape == (3,)
    assert tree["@attrs"]["seed"] == 20240
    assert (tmp_path / "study-mismatch.png").stat().st_size > 0


def test_a_case_iii_mismatch_study_runs_the_case_iii_design(tmp_path: Path,
                                                             capsys: pytest.CaptureFixture[str]
                                                             ) -> None:
    # simulate case-iii reads synth-<kind>-iii.h5; so does the mismatch study of case iii
    # (it read the case ii design before).  The ii file here is not a controller file, so
    # a study that read it would fail (exit 2).
    sim = write_config(tmp_path)
    write_pi(tmp_path / "synth-h2-iii.h5")
    (tmp_path / "synth-h2-ii.h5").write_text("not a controller file")
    cfg = tmp_path / "study.yaml"
    cfg.write_text(yaml.safe_dump({"simulate_config": str(sim),
                                   "mismatch": {"draws": 1, "end_time": 0.6,
                                                "case": "case-iii"}}))
    assert main(["study", "mismatch", str(cfg), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["case"] == "case-iii"


def test_unknown_study_is_exit_2(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["study", "speed-of-light"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "unknown study 'speed-of-light'" in err


def test_report_table_verdicts_and_missing_runs(tmp_path: Path,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    sim = write_config(tmp_path)
    write_pi(tmp_path / "synth-h2-ii.h5")
    assert main(["simulate", "case-ii", str(sim), "--json"]) == 0
    (tmp_path / "sim-case-iii-h2.err").write_text(
        "hystctl: error: control step 5e-05 s is too large for a stable sampled loop\n")
    capsys.readouterr()
    assert main(["report", str(tmp_path), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    text = (tmp_path / "report.md").read_text()
    ours = summary["simulations"]["case-ii/h2"]["max_error_um"]
    row = next(line for line in text.splitlines() if line.startswith("| case-ii | h2 |"))
    assert f"{ours:.2f}" in row and "under 2 um (Fig. 16)" in row
    assert "[r, y, e](sim-case-ii-h2.png)" in row
    assert "**case-iii / h2** did not run: `control step 5e-05 s" in text
    assert summary["simulations"]["case-iii/h2"]["error"].startswith("control step")


def test_report_has_one_50hz_row_per_structure(tmp_path: Path,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    # A run in results/2dof (make milling-50hz's folder for the 2-DOF structure) is a row
    # of the Section 4 table labelled with its structure, beside the section explaining it.
    sim = write_config(tmp_path)
    write_pi(tmp_path / "synth-h2-ii.h5")
    (tmp_path / "2dof").mkdir()
    assert main(["simulate", "case-ii", str(sim), "--out",
                 str(tmp_path / "2dof" / "sim50-case-ii-h2.h5"), "--json"]) == 0
    capsys.readouterr()
    assert main(["report", str(tmp_path), "--json"]) == 0
    text = (tmp_path / "report.md").read_text()
    row = next(line for line in text.splitlines() if line.startswith("| case-ii @ 50 Hz |"))
    assert "| h2 | ii, 2dof |" in row and "2dof/sim50-case-ii-h2.png" in row
    assert "### 3000 rpm with the synthesized 2-DOF structure" in text


def test_report_marks_unconverged_and_unstable_runs() -> None:
    # A run whose measured halved-step change exceeds its threshold is never labelled
    # converged, and an unstable run prints UNSTABLE, never a number.
    from hystctl.experiments.report import build_report

    def sim(peak, change, unstable=False):
        return {"metrics": {"max_error_um": peak, "rms_error_um": 1.0, "hold_max_error_um": 9.9,
                            "meets_tolerance": peak <= 2.0 and not unstable,
                            "unstable": unstable},
                "convergence": {"relative_change": change, "threshold": 0.05,
                                "measured": change == change, "converged": True},
                "figures": []}

    sims = {("case-iii", "hinf"): sim(5.66, 0.093), ("case-ii", "h2"): sim(1.68, 0.017),
            ("case-i", "h2"): sim(float("nan"), float("nan"), unstable=True)}
    text = build_report(sims, {}, make_all_seconds=None, bench=None, config_notes={})
    row = next(x for x in text.splitlines() if x.startswith("| case-iii | hinf |"))
    assert "9.3 % **NOT CONVERGED**" in row and "(converged)" not in row
    assert "UNDETERMINED (not converged, no ensemble)" in row  # one member is no verdict
    assert "1.7 % (converged)" in next(x for x in text.splitlines()
                                       if x.startswith("| case-ii | h2 |"))
    bad = next(x for x in text.splitlines() if x.startswith("| case-i | h2 |"))
    assert "UNSTABLE" in bad and "9.90" not in bad and "not measured" in bad


def test_case_iii_explanation_is_written_from_the_stored_numbers() -> None:
    # The note quotes the run's own diagnostics and the studies; different numbers give a
    # different text (no fixed paragraph).
    from hystctl.experiments.report import build_report

    def text_for(upper, lower, no_tone):
        diag = {"upper_quarter_max_error_um": upper, "lower_quarter_max_error_um": lower,
                "dominant_frequency_hz": 20.0, "dominant_amplitude_um": 0.9,
                "stroke_amplitude_um": 0.4, "tone_amplitude_um": 1.0,
                "hold_dominant_frequency_hz": 20.0, "hold_dominant_amplitude_um": 4.1,
                "no_tone_max_error_um": no_tone}
        sims = {("case-iii", "h2"): {"metrics": {
            "max_error_um": max(upper, lower), "rms_error_um": 1.5, "hold_max_error_um": 5.5,
            "meets_tolerance": False, "unstable": False, "tolerance_um": 2.0},
            "diagnostics": diag, "figures": []}}
        sf = {"rows": [{"controller": "h2", "factor": f, "scale_factor": 7.6 * f,
                        "max_error_um": p, "meets_tolerance": False,
                        "unstable": False} for f, p in ((0.8, 3.4),
                                                                            (1.2, 6.4))],
              "summary": {"nominal_scale_factor": 7.6}}
        return build_report(sims, {"scale-factor": sf}, make_all_seconds=None, bench=None,
                            config_notes={})

    a = text_for(2.64, 4.41, 1.81)
    assert "2.64 um in the upper quarter" in a and "4.41 um in the lower quarter" in a
    assert "opposite of the paper's ordering" in a
    assert "20.0 Hz at 0.90 um" in a and "mostly an oscillation" in a
    assert "peaks at 1.81 um (within 2 um)" in a and "3.40-6.40 um" in a
    b = text_for(4.5, 3.5, 2.5)
    assert "as in the paper" in b and "still over 2 um" in b


def test_report_derives_counts_and_flags_from_the_data() -> None:
    # The mismatch text counts the parameters it was given; the Delta-H table leads with
    # the (deterministic) evaluation count and prints UNSTABLE for an unstable row; case
    # i H2 at 1.62 um (our measured peak) is compared with the paper's ~1 um, not 2 um.
    from hystctl.experiments.report import build_report

    mm = {"rows": [], "summary": {"spread": 0.1, "draws": 3, "seed": 1, "horizon_s": 3.0,
                                  "parameters": "remanence, density_scale",
                                  "nominal_max_error_um": 1.7, "median_max_error_um": 2.0,
                                  "p95_max_error_um": 2.5, "worst_max_error_um": 2.6,
                                  "fraction_meeting_tolerance": 0.5, "unstable_draws": 0}}
    row = {"inverse": "algorithm1", "field_step_A_per_m": 5000.0, "evaluations_per_sample": 1.0,
           "max_error_um": float("nan"), "rms_error_um": float("nan"), "unstable": True,
           "max_abs_d_A_per_m": float("nan"), "inverse_us_per_sample": 0.4,
           "inverse_us_spread": 0.03, "timing_repeats": 15}
    sims = {("case-i", "h2"): {"metrics": {"max_error_um": 1.62, "rms_error_um": 0.63,
                                           "hold_max_error_um": 1.74, "meets_tolerance": True,
                                           "unstable": False}, "figures": []}}
    text = build_report(sims, {"mismatch": mm, "delta-h": {"rows": [row], "summary": {}}},
                        make_all_seconds=None, bench=None, config_notes={})
    assert "2 HEM parameters: remanence, density_scale" in text and "six HEM" not in text
    dh = next(x for x in text.splitlines() if x.startswith("| algorithm1 | 5000 |"))
    assert dh.startswith("| algorithm1 | 5000 | 1.00 | UNSTABLE |") and "median of 15" in dh
    case_i = next(x for x in text.splitlines() if x.startswith("| case-i | h2 |"))
    assert "partly: passes 2 um, above the paper's 1 um" in case_i
    assert "milling peak is 1.62 um, 1.6x that" in text


@pytest.mark.parametrize(
    "case, metrics, verdict",
    [
        ("case-ii", {"max_error_um": 1.5, "meets_tolerance": True, "unstable": False}, "yes"),
        ("case-ii", {"max_error_um": 2.5, "meets_tolerance": False, "unstable": False}, "no"),
        ("case-iii", {"max_error_um": 6.5, "meets_tolerance": False, "unstable": False}, "yes"),
        ("case-iii", {"max_error_um": 3.0, "meets_tolerance": False, "unstable": False},
         "partly"),
        ("case-iii", {"max_error_um": 1.0, "meets_tolerance": True, "unstable": False}, "no"),
        ("case-i", {"max_error_um": float("nan"), "meets_tolerance": False, "unstable": True},
         "no: unstable"),
    ],
)
def test_paper_verdicts(case: str, metrics: dict, verdict: str) -> None:
    # The paper's outcomes (Section 4): cases i and ii pass 2 um; case iii fails at 6-7 um.
    from hystctl.experiments.report import paper_verdict

    assert paper_verdict(case, metrics, None).startswith(verdict)


def test_speed_linear_numbers_match_python_control_and_a_brute_force_minimum() -> None:
    # |S| of the study equals python-control's 1 / (1 + P K) (independent tool) to
    # round-off; the bound 1 / (1 + |W_e P / W_u|^2) equals a brute-force minimum over a
    # grid of complex S of |W_e S|^2 + |W_u (1 - S) / P|^2 (the r channel's cost, Section
    # 3.2 weights: gamma_e 1.8e6, eps_e 1e-8, W_u 5e-6).  Grid step 1e-3: tolerance 2e-3.
    import control

    k = _controller()
    f = 50.0
    plant = control.ss(*SIM.transducer.state_space())
    loop = control.feedback(1, plant * control.ss(k.A, k.B, k.C, k.D))
    expected = complex(loop(2j * np.pi * f))
    assert st.sensitivity(k, SIM, f) == pytest.approx(expected, rel=1e-9)
    gain, pole, wu = 1.8e6, 1e-8, 5e-6
    s = 2j * np.pi * f
    we, p = gain / (s + pole), complex(plant(s))
    re, im = np.meshgrid(np.linspace(0.5, 1.2, 701), np.linspace(-0.3, 0.3, 601))
    grid = re + 1j * im
    cost = abs(we * grid) ** 2 + abs(wu * (1 - grid) / p) ** 2
    best = abs(grid.ravel()[np.argmin(cost)])
    assert st.sensitivity_bound(gain, pole, wu, SIM, f) == pytest.approx(best, abs=2e-3)
    # and the value docs/weights.md derives by hand (|W_e P / W_u| = 0.245 at 50 Hz).
    assert st.sensitivity_bound(gain, pole, wu, SIM, f) == pytest.approx(0.944, abs=1e-3)


@pytest.mark.slow
def test_milling_50hz_study_with_its_syntheses(monkeypatch: pytest.MonkeyPatch) -> None:
    # The shipped 50 Hz study: every variant x kind x case runs (no synthesis failure);
    # each row's linear numbers are consistent: |T(60 Hz)| = |1 - S(60 Hz)| >= 0 and the
    # quasi-static estimate |S(50 Hz)| x 50 um is within 25 % of the simulated peak for
    # the recentred cases i and ii, where the stroke-frequency error dominates (README:
    # 47.3 um linear vs 51.9 um simulated, 9 %; 25 % leaves room for the tone and transient).
    from hystctl.cli.study import _speed_controllers
    from hystctl.io.config import load_config

    repo = Path(__file__).resolve().parents[1]
    monkeypatch.chdir(repo)
    cfg = load_config(st.StudyConfig, repo / "configs" / "study.yaml")
    sim = load_config(SimulateConfig, repo / "configs" / "simulate.yaml")
    ctrls, weights = _speed_controllers(cfg, ("h2", "hinf"))
    assert len(ctrls) == 4 * len(cfg.speed.variants)
    res = st.run_speed(cfg, sim, {k: v[0] for k, v in ctrls.items()}, weights)
    assert len(res.rows) == 6 * len(cfg.speed.variants)
    assert not [r for r in res.rows if "error" in r]
    for r in res.rows:
        if r["variant"] == "recentred" and r["case"] != "case-iii":
            assert r["linear_error_estimate_um"] == pytest.approx(r["max_error_um"], rel=0.25)
    assert res.summary["runs"] == len(res.rows)


def test_report_has_the_diagnosis_section() -> None:
    from hystctl.experiments.report import build_report

    # one row per `hystctl diagnose --json` summary, with its cause, regime and gain
    d = {"cause": "lognormal_coercivity", "regime": "misfit-dominated", "gain": 0.534,
         "base": {"holdout_rmse": 0.0277}, "extended": {"holdout_rmse": 0.0129},
         "holdout": ["loop_1_Hmax_8.csv"], "evidence": "lognormal_coercivity explains it."}
    text = build_report({}, {}, make_all_seconds=None, bench=None, config_notes={},
                        diagnoses={"diagnose-mnzn": d})
    assert "## Model discrepancy" in text
    assert ("| diagnose-mnzn | `lognormal_coercivity` | misfit-dominated | 2.77% -> 1.29% | "
            "53% | loop_1_Hmax_8.csv |") in text
    assert "Model discrepancy" not in build_report({}, {}, make_all_seconds=None, bench=None,
                                                   config_notes={})
