"""``hystctl fit``: the default run, and bad input (exit 2, one line, nothing written)."""

from __future__ import annotations

import json
import math
import os
import stat
from pathlib import Path

import numpy as np
import pytest

from hystctl.cli import main
from hystctl.errors import FitError
from hystctl.experiments.fit import FitConfig, FitSettings, run_fit, synthetic_experiments
from hystctl.fitting import DEFAULT_RCOND, hem_combinations, hem_observables
from hystctl.io.config import load_config
from hystctl.io.data import read_dataset
from hystctl.io.hdf5 import read_result
from hystctl.models.parameters import TERFENOL_D, QuadratureSettings

REPO = Path(__file__).resolve().parents[1]


def _bad(capsys, tmp_path: Path, argv: list[str], fragment: str) -> None:
    out = tmp_path / "out" / "fit.h5"
    code = main(["fit", *argv, "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2, err
    assert err.count("\n") == 1 and fragment in err, err
    assert not out.parent.exists() or not list(out.parent.iterdir())


def _assert_intervals_meaningful(summary: dict) -> None:
    """No reported interval of a positive quantity reaches below zero.

    Every fitted HEM quantity (chi, M_irr, Hc_bar, b, b_bar, zeta, C/eta, C*M_R
    and the paper symbols) is positive, so a +- half-width at least as large as
    the value means nothing (hystctl.fitting.positive_interval_reason); a
    one-sided profile interval [0, X] is a bound, reported with confidence null.
    """
    values = {**summary["parameters"], **summary["identifiable"]}
    for key in ("confidence", "identifiable_confidence"):
        for name, half in summary[key].items():
            if half is not None:
                assert values[name] > 0 and values[name] - half > 0, (key, name, half)
    assert set(summary["identifiable_confidence"]) == set(summary["identifiable"])
    assert all(h is not None for h in summary["identifiable_confidence"].values())
    for name, iv in summary["intervals"].items():
        if iv is None:
            continue
        lo, hi = iv
        assert lo is not None and lo >= 0, (name, iv)
        if lo == 0 or hi is None:  # one-sided: a bound, never a +-
            assert name in summary["one_sided_bounds"], name
            assert summary["confidence"].get(name) is None, name
            assert name not in summary["identifiable"], name
    for name in summary["one_sided_bounds"]:
        assert "bound only" in summary["reasons"][name], name
    for sym, half in summary["confidence"].items():
        if half is None:
            assert summary["reasons"][sym], sym


def _assert_weak_directions_reported(summary: dict) -> None:
    """Every singular direction below fit.weak_threshold is named in the notes; below
    the fit's rcond (hystctl.fitting.DEFAULT_RCOND) it is "not identifiable"."""
    weak_threshold = FitSettings().weak_threshold
    rel = summary["relative_singular_values"]
    listed = sorted(d["relative_singular_value"] for d in summary["weak_directions"])
    assert listed == pytest.approx(sorted(v for v in rel if v < weak_threshold), rel=1e-12)
    for d in summary["weak_directions"]:
        status = ("not identifiable" if d["relative_singular_value"] < DEFAULT_RCOND
                  else "poorly determined")
        assert d["status"] == status and d["parameters"], d
        assert any(d["combination"] in n and status in n for n in summary["notes"]), d


def test_default_config_recovers_terfenol(capsys, tmp_path: Path) -> None:
    out = tmp_path / "fit.h5"
    assert main(["fit", str(REPO / "configs" / "fit.yaml"), "--out", str(out), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["converged"] is True
    q64 = QuadratureSettings(64, 64)  # configs/fit.yaml's quadrature (sum(w) depends on it)
    truth = {**hem_observables(TERFENOL_D, q64), **hem_combinations(TERFENOL_D)}
    # Section 2.1 values; the identifiable ones must lie within their 95 % intervals
    # and within 5 % (the acceptance criterion).
    assert {"C/eta", "C*M_R", "chi", "M_irr", "b", "b_bar", "zeta"} <= set(summary["identifiable"])
    for name, value in summary["identifiable"].items():
        half = summary["identifiable_confidence"][name]
        assert abs(value - truth[name]) <= half, name
        assert abs(value / truth[name] - 1) < 0.05, name
    # Every reported interval (paper symbols) holds the true value.
    paper = {"Hc_bar": 300.0, "M_R": 3.7e4, "eta": 14.0, "b": 1e8, "b_bar": 8e8,
             "C": 2.52e-8, "zeta": 4.5e-15}
    for sym, half in summary["confidence"].items():
        if half is not None:
            assert abs(summary["parameters"][sym] - paper[sym]) <= half, sym
        else:
            assert summary["reasons"][sym]
    _assert_intervals_meaningful(summary)
    _assert_weak_directions_reported(summary)
    # Hc_bar is not held at the truth: it has a profile-likelihood interval.
    assert summary["held"] == {}
    lo, hi = summary["intervals"]["Hc_bar"]
    assert lo <= 300.0 <= (math.inf if hi is None else hi)
    assert summary["parameters"]["Hc_bar"] != 300.0
    for sym in ("C", "M_R", "eta"):
        assert summary["confidence"][sym] is None and "not identifiable" in summary["reasons"][sym]
    # The noise is 0.5 % of range: a converged fit reaches about that RMSE.
    assert summary["fit_rmse"]["M"]["percent"] < 0.6
    assert summary["validate_rmse"]["M"]["percent"] < 1.0
    tree = read_result(out)
    assert tree["@attrs"]["seed"] == 20240 and tree["@attrs"]["config_hash"]
    assert np.asarray(tree["fit_data"]["00"]["model_magnetization"]).size == 1500
    # "C/eta" is one dataset (stored as C_over_eta), not a group C holding eta.
    for group in ("identifiable", "truth"):
        assert isinstance(tree[group]["C/eta"], float) and "C" not in tree[group], group
    assert tree["identifiable"]["C/eta"] == summary["identifiable"]["C/eta"]
    assert tree["@attrs"]["nfev"] == summary["nfev"]  # all refits, as in the JSON
    for name, iv in summary["intervals"].items():
        if iv is not None:
            lo, hi = tree["intervals"][name]
            assert lo == iv[0] and hi == (math.inf if iv[1] is None else iv[1]), name
    np.testing.assert_array_equal(tree["profiles"]["Hc_bar"]["values"],
                                  summary["profiles"]["Hc_bar"]["values"])
    assert out.with_suffix(".png").exists()


def test_embedded_default_is_configs_fit_yaml() -> None:
    # `hystctl fit` with no CONFIG runs FitConfig(); it must be the documented
    # default, configs/fit.yaml, including its 64 x 64 fitting quadrature.
    assert FitConfig().quadrature == QuadratureSettings(64, 64)
    assert load_config(FitConfig, REPO / "configs" / "fit.yaml") == FitConfig()


def test_malformed_yaml(capsys, tmp_path: Path) -> None:
    cfg = tmp_path / "bad.yaml"
    cfg.write_text("model: [unclosed\n")
    _bad(capsys, tmp_path, [str(cfg)], "malformed YAML")


def test_unknown_key(capsys, tmp_path: Path) -> None:
    cfg = tmp_path / "bad.yaml"
    cfg.write_text("model:\n  coercive_feld_mean: 300\n")
    _bad(capsys, tmp_path, [str(cfg)], "unknown key 'model.coercive_feld_mean'")


def test_wrong_type(capsys, tmp_path: Path) -> None:
    cfg = tmp_path / "bad.yaml"
    cfg.write_text("fit:\n  max_nfev: many\n")
    _bad(capsys, tmp_path, [str(cfg)], "fit.max_nfev")


def test_negative_coercive_field(capsys, tmp_path: Path) -> None:
    cfg = tmp_path / "bad.yaml"
    cfg.write_text("model:\n  coercive_field_mean: -300\n")
    _bad(capsys, tmp_path, [str(cfg)], "coercive_field_mean")


def test_zero_amplitude(capsys, tmp_path: Path) -> None:
    cfg = tmp_path / "bad.yaml"
    cfg.write_text("synthetic:\n  amplitudes: [0.0]\n")
    _bad(capsys, tmp_path, [str(cfg)], "amplitudes")


def test_bad_data_file(capsys, tmp_path: Path) -> None:
    data = tmp_path / "bad.csv"
    data.write_text("H,M\n" + "\n".join(f"{i},{i}" for i in range(12)) + "\n1,abc\n")
    _bad(capsys, tmp_path, ["--data", str(data)], "bad.csv:14: column 'M' is not a number")


def test_fit_that_does_not_converge(capsys, tmp_path: Path) -> None:
    cfg = tmp_path / "tiny.yaml"
    cfg.write_text("quadrature:\n  coercive_points: 16\n  interaction_points: 16\n"
                   "fit:\n  max_nfev: 1\n")
    _bad(capsys, tmp_path, [str(cfg)], "did not converge")
    # ...and names the final cost.


def test_nonconvergence_message_has_cost(capsys, tmp_path: Path) -> None:
    cfg = tmp_path / "tiny.yaml"
    cfg.write_text("quadrature:\n  coercive_points: 16\n  interaction_points: 16\n"
                   "fit:\n  max_nfev: 1\n")
    _bad(capsys, tmp_path, [str(cfg)], "final cost")


@pytest.mark.slow
def test_real_ferrite_fit(capsys, tmp_path: Path, measured_dir: Path) -> None:
    out = tmp_path / "mnzn.h5"
    folder = measured_dir / "mnzn-ferrite"
    code = main(["fit", str(REPO / "configs" / "fit-mnzn.yaml"), "--data",
                 str(folder / "loop_4_Hmax_80.csv"),
                 "--validate", str(folder / "loop_1_Hmax_8.csv"),
                 "--validate", str(folder / "loop_2_Hmax_16.csv"), "--out", str(out), "--json"])
    assert code == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["converged"]
    _assert_intervals_meaningful(summary)
    # Reference predictor: the best straight line M = a H through the origin, fitted
    # to the same largest loop (no hysteresis, no saturation).
    exps = {e.name: e for e in read_dataset([folder])}
    big = exps["concentric loop 4 of 4"]
    slope = float(big.field @ big.magnetization / (big.field @ big.field))

    def line_percent(e) -> float:
        return 100 * float(np.sqrt(np.mean((slope * e.field - e.magnetization) ** 2))
                           / np.ptp(e.magnetization))

    # Fit: 0.95 % of range measured (README, configs/fit-mnzn.yaml); 2 % leaves a
    # factor 2 for optimizer/platform differences and is still 6x below the line's
    # 12.4 %, so a fit that missed the loop's hysteresis fails.
    fit_pct = summary["fit_rmse"]["M"]["percent"]
    assert fit_pct < 2.0 and fit_pct < line_percent(big) / 5, fit_pct
    # Validation (the model misses the small loops, README: loop 1 10.9 %, loop 2
    # 6.2 %): each predicted loop must beat the straight line (17.2 %, 19.2 %) and
    # stay within 1.4x of the README numbers (15 %, 9 %).
    each = summary["validate_rmse_each"]
    assert set(each) == {"concentric loop 1 of 4", "concentric loop 2 of 4"}
    for name, limit in (("concentric loop 1 of 4", 15.0), ("concentric loop 2 of 4", 9.0)):
        pct = each[name]["M"]["percent"]
        assert pct < limit and pct < line_percent(exps[name]), (name, pct)
    # Pooled over loops 1-2 (range of both): 6.1 % measured with this command; 1.4x.
    assert summary["validate_rmse"]["M"]["percent"] < 8.5


@pytest.mark.slow
@pytest.mark.parametrize("seed", [1, 2, 3, 4, 5])
def test_default_fit_covers_truth_on_other_seeds(capsys, tmp_path: Path, seed: int) -> None:
    # Coverage on other noise seeds: every reported interval holds the Section 2.1
    # truth, and the well-determined quantities come back within 5 %.
    cfg = tmp_path / "fit.yaml"
    text = (REPO / "configs" / "fit.yaml").read_text().replace("seed: 20240", f"seed: {seed}")
    cfg.write_text(text)
    assert main(["fit", str(cfg), "--out", str(tmp_path / "f.h5"), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    truth = {**hem_observables(TERFENOL_D, QuadratureSettings(64, 64)),
             **hem_combinations(TERFENOL_D)}
    for name, (lo, hi) in ((k, v) for k, v in summary["intervals"].items() if v):
        assert lo <= truth[name] <= (math.inf if hi is None else hi), (seed, name, lo, hi)
    _assert_intervals_meaningful(summary)
    for name, value in summary["identifiable"].items():
        assert abs(value / truth[name] - 1) < 0.05, (seed, name)


def test_real_steel_fit_reports_no_interval_below_zero(capsys, tmp_path: Path,
                                                         measured_dir: Path) -> None:
    # configs/fit-steel.yaml (the largest M130-27S loop) is the case where the
    # Jacobian half-widths of b, b_bar and C/eta exceeded their values (b 755 +- 790
    # before the rule was applied to the derived quantities too): they must come
    # back as not determined, not as identifiable with an interval through zero.
    folder = measured_dir / "m130-27s-steel"
    out = tmp_path / "steel.h5"
    code = main(["fit", str(REPO / "configs" / "fit-steel.yaml"),
                 "--data", str(folder / "loop_3_Hmax_217.csv"),
                 "--validate", str(folder / "loop_1_Hmax_18.csv"),
                 "--out", str(out), "--json"])
    assert code == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["converged"] is True
    _assert_intervals_meaningful(summary)
    _assert_weak_directions_reported(summary)


QUICK_YAML = """\
quadrature: {coercive_points: 16, interaction_points: 16}
synthetic: {samples_per_period: 200}
fit: {profile_points: 3, search_points: 4, resolution_check: 0}
"""


@pytest.fixture(scope="module")
def quick_result(tmp_path_factory):
    """A fast converged fit (16 x 16, short drive, small searches) for the CLI's edges."""
    cfg = tmp_path_factory.mktemp("quick") / "quick.yaml"
    cfg.write_text(QUICK_YAML)
    config = load_config(FitConfig, cfg)
    exps = synthetic_experiments(config)
    return cfg, run_fit(config, exps[:1], exps[1:], seed=config.synthetic.seed)


def test_text_summary_prints_the_identifiable_combinations(capsys, tmp_path: Path,
                                                           quick_result, monkeypatch) -> None:
    cfg, result = quick_result
    monkeypatch.setattr("hystctl.cli.fit.run_fit", lambda *a, **k: result)
    assert main(["fit", str(cfg), "--out", str(tmp_path / "q.h5")]) == 0
    text = capsys.readouterr().out
    for name in ("C/eta", "C*M_R"):
        value = result.identifiable[name]
        half = result.identifiable_confidence[name]
        assert f"{name:7s} = {value:.5g} +- {half:.2g}" in text, text
    for d in result.weak_directions:
        assert d["combination"] in text


@pytest.mark.parametrize(("target", "message"), [("plot_fit", "cannot plot"),
                                               ("fit_result.write", "cannot write")])
def test_a_plot_or_write_failure_leaves_no_new_file(capsys, tmp_path: Path, quick_result,
                                                    monkeypatch, target, message) -> None:
    cfg, result = quick_result
    monkeypatch.setattr("hystctl.cli.fit.run_fit", lambda *a, **k: result)

    def boom(*args, **kwargs):
        raise FitError(message)

    monkeypatch.setattr(f"hystctl.cli.fit.{target}", boom)
    _bad(capsys, tmp_path, [str(cfg)], message)


def test_result_and_figure_are_world_readable(tmp_path: Path, quick_result,
                                              monkeypatch) -> None:
    cfg, result = quick_result
    monkeypatch.setattr("hystctl.cli.fit.run_fit", lambda *a, **k: result)
    old = os.umask(0o022)
    try:
        assert main(["fit", str(cfg), "--out", str(tmp_path / "q.h5"), "--json"]) == 0
    finally:
        os.umask(old)
    for name in ("q.h5", "q.png"):
        assert stat.S_IMODE((tmp_path / name).stat().st_mode) == 0o644, name
    assert sorted(p.name for p in tmp_path.iterdir()) == ["q.h5", "q.png"]
