"""Results that know their inputs, and a report that opens with the answer.

* a run of another model never takes the paper's run's name: ``simulate case-ii`` plain
  and with ``--model`` into one folder leaves both files, and ``hystctl report`` lists
  both, each named with its model (read from the files' provenance, no JSON side file);
* the report's first table holds each of the paper's claims with the verdict the run's
  own result stores, and its converged flag names the change that is over the threshold;
* the simulate-time physics checks: a model driven past its data, a model without strain
  data on the default magnetostriction constant; each one line, stored and reported.

The runs are the cheapest simulate of tests/test_cli_simulate.py (0.6 s of loop, a PI
controller, 16 x 16 relays); the model files are minimal fit results written with the
layout of :mod:`hystctl.results.fit` (the ``model`` group, the config's quadrature and
the ``fit_data`` groups the checks read), so their data range is known exactly.
"""

from __future__ import annotations

import contextlib
import dataclasses
import io
import json
from pathlib import Path

import numpy as np
import pytest

from hystctl.cli import main
from hystctl.experiments.names import model_tag, run_tag, structure_tag
from hystctl.experiments.physics import FittedData, physics_warnings
from hystctl.experiments.report import build_report
from hystctl.io.hdf5 import read_result, write_result
from hystctl.models.parameters import TERFENOL_D
from tests.test_cli_simulate import write_config, write_pi
from tests.test_hdf5_xarray import NO_CHECKS
from tests.test_hostile_input import one_line_exit_2

#: The halved-step check with one round-off probe per rate: 4 loop runs for a converged
#: flag that is measured, not assumed.
CHECKED = {**NO_CHECKS, "halved_step": True, "convergence_probes": 1}


def fit_file(path: Path, peak_field: float, chi: float = 25.0, strain: bool = False,
             zeta: float = TERFENOL_D.magnetoelastic_coupling) -> Path:
    """A ``hystctl fit`` result of the paper's set fitted to one loop reaching
    ``peak_field`` [A/m] with M = chi H (and a strain column where ``strain``)."""
    h = np.linspace(-peak_field, peak_field, 41)
    loop = {"@attrs": {"name": "loop"}, "field": h, "magnetization": chi * h,
            "strain": zeta * (chi * h) ** 2 if strain else None}
    params = dataclasses.asdict(dataclasses.replace(TERFENOL_D, magnetoelastic_coupling=zeta))
    return write_result(path, {"model": {"@attrs": params}, "fit_data": {"00": loop}},
                        {"quadrature": {"coercive_points": 16, "interaction_points": 16}},
                        1, "fit")


def _run(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[dict, str]:
    assert main([*argv, "--json"]) == 0
    captured = capsys.readouterr()
    return json.loads(captured.out), captured.err


@pytest.fixture(scope="module")
def folder(tmp_path_factory: pytest.TempPathFactory) -> dict:
    """One results folder: case i, ii (checked) and iii of the paper's set, and case ii
    with a model file fitted to a small loop without strain, all with default names."""
    d = tmp_path_factory.mktemp("results")
    for design in ("ii", "iii"):
        write_pi(d / f"synth-h2-{design}.h5")
    quick = write_config(d, checks=NO_CHECKS).rename(d / "quick.yaml")
    checked = write_config(d, checks=CHECKED)
    rod = fit_file(d / "rod-fit.h5", peak_field=2e3)
    runs = {}
    for key, argv in (("case-i", ["simulate", "case-i", str(quick)]),
                      ("case-ii", ["simulate", "case-ii", str(checked)]),
                      ("case-iii", ["simulate", "case-iii", str(quick)]),
                      ("model", ["simulate", "case-ii", str(quick), "--model", str(rod)])):
        out = io.StringIO()
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(io.StringIO()):
            assert main([*argv, "--json"]) == 0, key
        runs[key] = Path(json.loads(out.getvalue())["out"])
    return {"dir": d, "runs": runs, "rod": rod}


def test_a_model_run_keeps_its_own_file_and_the_report_names_both(
        folder: dict, capsys: pytest.CaptureFixture[str]) -> None:
    d, runs, rod = folder["dir"], folder["runs"], folder["rod"]
    assert runs["case-ii"] == d / "sim-case-ii-h2.h5"  # the paper's name, unchanged
    assert runs["model"] == d / "sim-case-ii-h2-rod-fit.h5"  # never the paper's
    assert runs["case-ii"].exists() and runs["model"].exists()
    attrs = read_result(runs["model"])["@attrs"]
    assert attrs["model_source"] == str(rod) and attrs["structure"] == "1dof"
    assert attrs["design"] == "ii"
    summary, _ = _run(["report", str(d), "--out", str(d / "report.md")], capsys)
    text = (d / "report.md").read_text()
    paper = next(x for x in text.splitlines() if x.startswith("| case ii, H2 |"))
    assert "the paper's Terfenol-D set" in paper and "[sim-case-ii-h2.h5]" in paper
    ours = next(x for x in text.splitlines() if "sim-case-ii-h2-rod-fit.h5" in x
                and x.startswith("| case ii, H2"))
    assert f"`{rod}`" in ours and "not in the paper" in ours
    # the Section 4 table's case ii row is the paper's run, not the model's
    row = next(x for x in text.splitlines() if x.startswith("| case-ii | h2 |"))
    assert "[r, y, e](sim-case-ii-h2.png)" in row
    assert "generated rod" not in text
    by_file = {r["file"]: r for r in summary["runs"]}
    assert by_file["sim-case-ii-h2.h5"]["paper_run"] is True
    assert by_file["sim-case-ii-h2.h5"]["model"].startswith("the paper's")
    assert by_file["sim-case-ii-h2-rod-fit.h5"]["paper_run"] is False
    assert by_file["sim-case-ii-h2-rod-fit.h5"]["model"] == str(rod)
    assert summary["simulations"]["case-ii/h2"]["file"] == "sim-case-ii-h2.h5"


def test_the_first_table_holds_each_claim_with_the_runs_own_verdict(
        folder: dict, capsys: pytest.CaptureFixture[str]) -> None:
    d, runs = folder["dir"], folder["runs"]
    inv = d / "invert.h5"
    small = d / "invert.yaml"
    small.write_text("material: terfenol-d\nquadrature: {coercive_points: 8, "
                     "interaction_points: 8, points_per_panel: 4}\nsignal: {amplitude: 4.0e5, "
                     "frequency: 1.0, sample_rate: 200.0, duration: 1.0}\n"
                     "inverse: {field_step: 20.0}\n")
    invert, _ = _run(["invert", str(small), "--out", str(inv)], capsys)
    _run(["report", str(d), "--out", str(d / "report.md")], capsys)
    lines = (d / "report.md").read_text().splitlines()
    head = lines.index("## Does the paper reproduce?")
    assert head < 5  # the report opens with the answer
    table = [x for x in lines[head:head + 20] if x.startswith("| ")][2:9]
    claims = [x.split(" | ")[0].lstrip("| ") for x in table]
    assert claims == ["Fig. 7: inverse error d", "case i, H2", "case i, H-infinity",
                      "case ii, H2", "case ii, H-infinity", "case iii, H2",
                      "case iii, H-infinity"]
    cells = {c: x.split(" | ") for c, x in zip(claims, table, strict=True)}
    # Figure 7: the stored verdict against the paper's 1 %
    assert invert["verdict"] == ("pass" if invert["algorithm1"]["max_rel_error"] < 0.01
                                 else "fail")
    assert cells["Fig. 7: inverse error d"][4] == invert["verdict"]
    assert f"{100 * invert['algorithm1']['max_rel_error']:.2f} %" in \
        cells["Fig. 7: inverse error d"][3]
    for claim, case in (("case i, H2", "case-i"), ("case ii, H2", "case-ii"),
                        ("case iii, H2", "case-iii")):
        tree = read_result(runs[case])
        assert cells[claim][4] == tree["@attrs"]["verdict"], claim
        conv = tree.get("convergence", {}).get("@attrs")
        flag = cells[claim][6]
        if conv is None:
            assert flag == "not checked"
        else:
            assert (flag == "yes") is bool(conv["converged"]), (claim, flag)
        assert f"{tree['metrics']['@attrs']['max_error_um']:.2f} um" in cells[claim][3]
    assert "no result" in cells["case ii, H-infinity"][3]


def test_a_not_converged_run_names_the_change_over_the_threshold() -> None:
    # Reference: a check whose halved step moved the peak 0.5 % while a round-off probe
    # moved it 53.7 %: the round-off spread is the cause, never the 0.5 %.
    conv = {"relative_change": 0.005, "threshold": 0.05, "measured": True,
            "converged": False, "roundoff_change": 0.537, "probes": 3,
            "halved_step_rate": 40000.0, "halved_step_max_error_um": 4.93}
    sims = {("case-iii", "hinf"): {
        "metrics": {"max_error_um": 4.95, "rms_error_um": 1.0, "hold_max_error_um": 2.0,
                    "meets_tolerance": False, "unstable": False},
        "convergence": conv, "figures": [], "verdict": "undetermined"}}
    text = build_report(sims, {}, make_all_seconds=None, bench=None, config_notes={})
    first = next(x for x in text.splitlines() if x.startswith("| case iii, H-infinity |"))
    assert "**NO**: round-off spread 53.7 % > 5 %" in first
    assert "| undetermined | undetermined: not converged" in first
    note = next(x for x in text.splitlines() if x.startswith("* **case-iii / hinf**"))
    assert "NOT converged (round-off spread 53.7 % > 5 %; the halved-step change, 0.5 %, " \
        "is within it)" in note
    row = next(x for x in text.splitlines() if x.startswith("| case-iii | hinf |"))
    assert "**NOT CONVERGED** (round-off spread 53.7 % > 5 %" in row


def test_a_model_driven_past_its_data_warns_in_one_line(
        folder: dict, capsys: pytest.CaptureFixture[str]) -> None:
    # The rod-fit data reach |H| = 2 kA/m and |M| = 50 kA/m; the case ii run drives the
    # rod to the paper's ~4e5 A/m.  Each warning is one line on stderr, stored in the
    # result and listed by the report; the data had no strain, so zeta is the default.
    d, runs = folder["dir"], folder["runs"]
    stored = json.loads(read_result(runs["model"])["@attrs"]["warnings"])
    assert len(stored) == 2
    past, strain = stored
    assert past.startswith("the rod is driven past the data its model") and "\n" not in past
    assert "the data's largest 50 kA/m" in past and "the data's largest 2 kA/m" in past
    m = read_result(runs["model"])["series"]["M"]
    assert f"|M| reaches {np.max(np.abs(m)) / 1e3:.4g} kA/m" in past
    assert "without strain data" in strain and "zeta = 4.5e-15" in strain
    assert "\n" not in strain
    # the paper's runs carry none
    assert json.loads(read_result(runs["case-ii"])["@attrs"]["warnings"]) == []
    # the CLI says each in one line
    _, err = _run(["simulate", "case-ii", str(d / "quick.yaml"), "--model", str(folder["rod"]),
                   "--out", str(d / "again" / "sim.h5")], capsys)
    assert err.splitlines() == [f"hystctl: warning: {w}" for w in stored]
    _run(["report", str(d), "--out", str(d / "report.md")], capsys)
    text = (d / "report.md").read_text()
    for w in stored:
        assert f"* `sim-case-ii-h2-rod-fit.h5`: {w}" in text.splitlines()


def test_a_model_whose_data_cover_the_run_and_had_strain_warns_nothing(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    write_pi(tmp_path / "synth-h2-ii.h5")
    cfg = write_config(tmp_path, checks=NO_CHECKS)
    wide = fit_file(tmp_path / "wide.h5", peak_field=1e5, chi=10.0, strain=True)
    summary, err = _run(["simulate", "case-ii", str(cfg), "--model", str(wide)], capsys)
    assert summary["warnings"] == [] and err == ""
    assert Path(summary["out"]).name == "sim-case-ii-h2-wide.h5"


def test_physics_checks_by_their_numbers() -> None:
    data = FittedData("rod.h5", field_peak=1e3, magnetization_peak=2e5, has_strain=False,
                      magnetoelastic_coupling=TERFENOL_D.magnetoelastic_coupling)
    h, m = np.array([np.nan, 500.0, -1500.0]), np.array([0.0, 3e5, -1e5])
    rod, strain = physics_warnings("case-ii", {"rod": data}, h, m)
    assert "|M| reaches 300 kA/m, 1.50x the data's largest 200 kA/m" in rod
    assert "|H| reaches 1.5 kA/m, 1.50x the data's largest 1 kA/m" in rod
    assert "default (Terfenol-D's)" in strain
    # case i runs no model in the loop; a fitted zeta or strain data silence the other
    assert physics_warnings("case-i", {"rod": data}, h, m) == [strain]
    fitted = dataclasses.replace(data, magnetoelastic_coupling=2e-15)
    assert physics_warnings("case-i", {"rod": fitted}, h, m) == []
    measured = dataclasses.replace(data, has_strain=True)
    assert physics_warnings("case-i", {"inverse": measured}, h, m) == []
    # within the data: nothing; the inverse is checked in case ii only
    inside = dataclasses.replace(data, field_peak=2e3, magnetization_peak=4e5,
                                 has_strain=True)
    assert physics_warnings("case-ii", {"rod": inside, "inverse": inside}, h, m) == []
    assert physics_warnings("case-iii", {"inverse": dataclasses.replace(
        data, has_strain=True)}, h, m) == []


def test_default_names_say_what_makes_a_run_differ() -> None:
    assert run_tag({}) == "" and structure_tag("1dof") == ""
    assert run_tag({"model_source": "results/rod-fit.h5"}) == "-rod-fit"
    assert run_tag({}, "2dof", repetitive=True) == "-2dof-repetitive"
    assert structure_tag("1dof", repetitive=True) == "repetitive"
    assert model_tag("results/diagnose-mnzn/diagnose.h5#extended") == "diagnose-mnzn"
    assert model_tag("results/diagnose/diagnose.h5#base") == "diagnose-base"
    assert model_tag("terfenol-d") == "terfenol-d"
    assert run_tag({"model_source": "a/rod fit.h5", "inverse_model_source": "b/inv.h5"},
                   "feedforward") == "-feedforward-rod-fit-inv-inv"
    same = {"model_source": "a.h5", "inverse_model_source": "a.h5"}
    assert run_tag(same) == "-a"


@pytest.mark.parametrize(("argv", "default"), [
    (["synth", "--h2"], "results/synth-h2-ii.h5"),
    (["synth", "--h2", "--structure", "feedforward"], "results/feedforward/synth-h2-ii.h5"),
    (["synth", "--hinf", "--structure", "2dof", "--case", "case-iii"],
     "results/2dof/synth-hinf-iii.h5"),
])
def test_synth_of_another_structure_defaults_to_a_folder_of_its_own(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str],
        argv: list[str], default: str) -> None:
    # 'results' is a file here, so the default output is named in the one-line refusal
    # before any synthesis runs
    monkeypatch.chdir(tmp_path)
    Path("results").write_text("x")
    err = one_line_exit_2(capsys, argv)
    assert default in err


def test_invert_of_a_model_file_defaults_to_its_own_name(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    rod = fit_file(tmp_path / "rod-fit.h5", peak_field=2e3)
    monkeypatch.chdir(tmp_path)
    Path("results").write_text("x")
    assert "results/invert.h5" in one_line_exit_2(capsys, ["invert"])
    assert "results/invert-rod-fit.h5" in one_line_exit_2(capsys, ["invert", "--model",
                                                                   str(rod)])
