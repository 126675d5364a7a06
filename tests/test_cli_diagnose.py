"""``hystctl diagnose`` end to end: JSON keys, output folder, bad input -> exit 2, one line."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from hystctl.cli import main
from hystctl.diagnosis.engine import choose_holdout
from hystctl.diagnosis.synthetic import SyntheticSpec, generate
from hystctl.io.data import read_dataset, write_experiment
from hystctl.io.hdf5 import read_result


@pytest.fixture(scope="module")
def dataset(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("syn")
    for e in generate(SyntheticSpec(effect="sensor_delay", seed=1)).experiments:
        write_experiment(folder / f"{e.name}.csv", e)
    return folder


def test_diagnose_json_and_outputs(dataset: Path, tmp_path: Path, capsys) -> None:
    out = tmp_path / "out"
    assert main(["diagnose", str(dataset), "--out", str(out), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    for key in ("cause", "candidates", "base", "extended", "gain", "holdout", "evidence"):
        assert key in summary
    assert summary["cause"] == "sensor_delay"
    assert summary["holdout"] == ["major_16Hz.csv", "minor_moderate_1Hz.csv", "dwell_b.csv"]
    assert 0 <= summary["gain"] <= 1
    for row in summary["candidates"]:
        assert {"cause", "holdout_rmse", "criterion", "accepted", "status"} <= set(row)
    assert 0 <= summary["gain_channel"] <= 1
    tree = read_result(out / "diagnose.h5")
    assert tree["@attrs"]["cause"] == "sensor_delay"
    assert "base" in tree and "extended" in tree and "config" in tree
    # provenance, residuals of every file and the candidate table are in the result
    assert tree["@attrs"]["hystctl_version"] and tree["@attrs"]["config_hash"]
    assert "seed" in tree["@attrs"]
    flat = json.dumps(tree, default=str)
    for name in ("major_1Hz", "dwell_b", "minor_biased_1Hz"):
        assert name in flat
    table = tree["candidates"]["table"]
    causes = {r["cause"] for r in (table if isinstance(table, list) else json.loads(table))}
    assert causes == {r["cause"] for r in summary["candidates"]}
    assert (out / "summary.md").read_text().startswith("# Model discrepancy")
    assert (out / "residuals.png").stat().st_size > 0
    assert (out / "fingerprints.png").stat().st_size > 0


def test_holdout_pattern_overrides(dataset: Path, tmp_path: Path, capsys) -> None:
    # a pattern matches the file name; the library's choice, no fit needed
    experiments = read_dataset(dataset)
    idx, _ = choose_holdout(experiments, ["minor_biased*"])
    assert [experiments[i].name for i in idx] == ["minor_biased_1Hz"]

    # end to end, the plumbing of --holdout: the flag repeats, and a pattern with a folder
    # matches the end of the path.  One cause, 16 x 16 relays (a config a user could
    # write to try patterns fast; the static validation is skipped without density_shape),
    # on every 4th sample of the files (the plumbing reads names, not samples: 16 s of
    # the suite's time on the full files, about a quarter of it on these)
    short = tmp_path / "short"
    short.mkdir()
    for e in experiments:
        write_experiment(short / f"{e.name}.csv", e.with_(
            field=e.field[::4], magnetization=e.magnetization[::4], time=e.time[::4],
            strain=None if e.strain is None else e.strain[::4]))
    cfg = tmp_path / "quick.yaml"
    cfg.write_text("diagnose:\n  quadrature_points: 16\n  causes: [sensor_delay]\n")
    code = main(["diagnose", str(short), "--holdout", "short/dwell_b.csv",
                 "--holdout", "major_4*", "--out", str(tmp_path / "o2"), "--json", str(cfg)])
    assert code == 0
    assert sorted(json.loads(capsys.readouterr().out)["holdout"]) == [
        "dwell_b.csv", "major_4Hz.csv"]
    # a plain glob never matches a folder name: the folder of these files is "syn0"
    # or similar, so "syn*" matches no file name and is refused
    assert main(["diagnose", str(dataset), "--holdout", "syn*", "--out",
                 str(tmp_path / "o3")]) == 2
    assert "matches no file" in capsys.readouterr().err


def _one_line_error(capsys) -> str:
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and err.startswith("hystctl: error:")
    return err


def test_single_file_exit_2(dataset: Path, tmp_path: Path, capsys) -> None:
    assert main(["diagnose", str(dataset / "dwell_a.csv"), "--out", str(tmp_path / "o")]) == 2
    assert "nothing to hold out" in _one_line_error(capsys)


def test_mixed_materials_exit_2(dataset: Path, tmp_path: Path, capsys) -> None:
    other = tmp_path / "other.csv"
    text = (dataset / "major_1Hz.csv").read_text().replace(
        "material: Terfenol-D (synthetic)", "material: MnZn ferrite")
    other.write_text(text)
    code = main(["diagnose", str(dataset / "dwell_a.csv"), str(other), "--out",
                 str(tmp_path / "o")])
    assert code == 2
    assert "mixes materials" in _one_line_error(capsys)


def test_missing_column_exit_2(tmp_path: Path, capsys) -> None:
    bad = tmp_path / "bad.csv"
    bad.write_text("t,H\n" + "\n".join(f"{k},{k}" for k in range(20)) + "\n")
    assert main(["diagnose", str(bad), str(bad), "--out", str(tmp_path / "o")]) == 2
    _one_line_error(capsys)


def test_too_short_exit_2(tmp_path: Path, capsys) -> None:
    for name in ("a", "b"):
        (tmp_path / f"{name}.csv").write_text(
            "H,M\n" + "\n".join(f"{k * 10.0},{k * 100.0}" for k in range(12)) + "\n")
    assert main(["diagnose", str(tmp_path / "a.csv"), str(tmp_path / "b.csv"),
                 "--out", str(tmp_path / "o")]) == 2
    assert "too short" in _one_line_error(capsys)


def test_measured_ferrite_runs_and_marks_untestable(measured_dir: Path, tmp_path: Path,
                                                    capsys) -> None:
    code = main(["diagnose", str(measured_dir / "mnzn-ferrite"), "--out", str(tmp_path / "o"),
                 "--json"])
    assert code == 0
    s = json.loads(capsys.readouterr().out)
    status = {r["cause"]: r["status"] for r in s["candidates"]
              if r["static_base"] == "parametric"}
    assert status["rate_dependence"] == "untestable"
    assert status["quartic_magnetostriction"] == "untestable"
    assert s["holdout"] == ["loop_1_Hmax_8.csv"]
    # the static bases left one loop out in turn (docs/static-validation.md): the
    # nonparametric density predicts the two inside-range loops within 3 % of their range
    # (measured 2.52 and 1.31 %), the parametric HEM does not (5.27, 2.93 %)
    v = s["static_validation"]
    assert v["better_base"] == "nonparametric"
    assert v["max_inside"]["nonparametric"] < 3.0 < v["max_inside"]["parametric"]
    # ... but every file held out in turn (the decision rule) includes the largest,
    # extrapolated loop, which the density predicts worse: measured gain -8.7 %
    # (interval -31 % to +18 %), so it does not clear; the lognormal density does
    verdicts = {v["cause"]: v for v in s["verdicts"] if v["static_base"] == "parametric"}
    assert status["density_shape"] == "rejected"
    assert "does not clear" in verdicts["density_shape"]["why"]
    assert s["model_free_evidence"]["rayleigh"] is not None
    # measured outcome (README "Measured data"): 129 samples per loop and a smooth
    # misfit, so the residual's differences give no noise floor (lag-1 at the 0.95
    # clip): the misfit-dominated regime, every testable cause refitted; the lognormal
    # density (10) cuts the held-out RMSE by about half: 48 % over every file held out in
    # turn (90 % interval 45-51 %), 53 % on the default held-out loop
    assert s["regime"] == "misfit-dominated"
    assert status["lognormal_coercivity"] in ("accepted", "rejected")
    assert status["sensor_offset"] in ("accepted", "rejected")
    assert s["cause"] == "lognormal_coercivity" and s["gain"] >= 0.4
    assert verdicts["lognormal_coercivity"]["interval"][0] > 0.4
