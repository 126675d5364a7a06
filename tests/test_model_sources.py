"""Model references beyond a fit result (issue 12): diagnose results, named sets, configs.

``hystctl.results.models.read_model`` loads the base or extended model of a
``hystctl diagnose`` result (``PATH``, ``PATH#extended``, ``PATH#base``) or a named
set; ``material: {from: REF}`` in a config does the same; ``hystctl study
discrepancy`` runs the loop with both models of a diagnosis.  The diagnose files here
are written with the layout of :mod:`hystctl.results.diagnose` (groups ``base`` and
``extended``, each with its ``cause`` and its fitted ``values``); the values are those
a real diagnosis of a rate-dependent synthetic set fitted (``make e2e``).  The real
diagnose -> discrepancy path is the slow test at the end.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import pytest
import yaml

from hystctl.cli import main
from hystctl.diagnosis.catalogue import static_parameters
from hystctl.diagnosis.coordinates import DIAGNOSIS_QUADRATURE
from hystctl.errors import ConfigError
from hystctl.io.hdf5 import read_result, write_result
from hystctl.models.parameters import TERFENOL_D
from hystctl.results.models import read_model
from tests.test_cli_simulate import write_config, write_pi
from tests.test_hostile_input import one_line_exit_2
from tests.test_model_reference import QUICK_FIT

BASE = {"coercive_field_mean": 572.27, "coercive_width": 6840.2, "interaction_width": 19715.5,
        "irreversible_magnetization": 375104.9, "magnetoelastic_coupling": 4.518e-15,
        "reversible_susceptibility": 0.71572}
TAU = 2.9e-5  # [s] what the diagnosis fitted (true 3.03e-5 s)


def diagnose_file(path: Path, cause: str = "rate_dependence", extra: dict | None = None,
                  static_base: str = "parametric", version: str | None = None) -> Path:
    """A diagnose result with a base fit and an extended fit of ``cause``."""
    extended = {**BASE, "coercive_field_mean": 537.86, **(extra or {"time_constant": TAU})}
    tree = {"@attrs": {"cause": cause, "static_base": static_base},
            "base": {"@attrs": {"cause": "none"}, "values": {"@attrs": BASE}},
            "extended": {"@attrs": {"cause": cause}, "values": {"@attrs": extended}}}
    write_result(path, tree, {"diagnose": {}}, None, "diagnose")
    if version is not None:
        import h5py

        with h5py.File(path, "a") as f:
            f.attrs["hystctl_version"] = version
    return path


def test_a_diagnose_result_gives_its_base_and_extended_models(tmp_path: Path) -> None:
    # Reference: the catalogue's own construction of the static base (static_parameters,
    # which build_model uses) from the stored values; the dynamic field is the stored tau.
    path = diagnose_file(tmp_path / "diagnose.h5")
    base = read_model(f"{path}#base", "simulate")
    extended = read_model(path, "simulate")  # no part: the accepted (extended) model
    assert base.params == static_parameters("none", BASE, DIAGNOSIS_QUADRATURE)
    assert not base.dynamic_loss.active and base.cause == "none"
    assert extended.cause == "rate_dependence"
    assert extended.dynamic_loss.time_constant == TAU
    assert extended.params.coercive_field_mean == pytest.approx(537.86)
    assert extended.source == f"{path}#extended"
    assert extended.sha256 == hashlib.sha256(path.read_bytes()).hexdigest()
    named = read_model("terfenol-d", "simulate")
    assert named.params == TERFENOL_D and named.kind == "named" and named.sha256 == ""


@pytest.mark.parametrize(("cause", "extra", "command", "needle"), [
    ("sensor_delay", {"delay": 1e-4}, "simulate", "cause sensor_delay"),
    ("rate_dependence+sensor_delay", {"time_constant": TAU, "delay": 1e-4}, "study",
     "cause sensor_delay"),
    ("quartic_magnetostriction", {"quartic_coefficient": 1e-40}, "simulate", "strain"),
    ("thermal_relaxation", {"thermal_energy_density": 1.0}, "simulate", "thermal"),
    ("rate_dependence", None, "invert", "cannot use rate dependence"),
])
def test_an_extension_a_command_cannot_use_is_refused(tmp_path: Path, cause, extra, command,
                                                      needle) -> None:
    path = diagnose_file(tmp_path / "d.h5", cause, extra)
    with pytest.raises(ConfigError, match=needle) as info:
        read_model(path, command)
    assert f"{path}#base" in str(info.value) and "\n" not in str(info.value)
    # the base model of the same file is fine
    assert read_model(f"{path}#base", command).cause == "none"


def test_bad_references_are_one_line_exit_2(tmp_path: Path, capsys) -> None:
    sim = write_config(tmp_path)
    write_pi(tmp_path / "synth-h2-ii.h5")
    newer = diagnose_file(tmp_path / "newer.h5", version="99.0.0")
    nonparametric = diagnose_file(tmp_path / "np.h5", static_base="nonparametric")
    diag = diagnose_file(tmp_path / "d.h5", "sensor_delay", {"delay": 1e-4})
    cases = [
        (["--model", f"{newer}"], "newer than this"),
        (["--model", f"{nonparametric}"], "nonparametric density"),
        (["--model", f"{diag}#middle"], "unknown model part 'middle'"),
        (["--model", f"{diag}"], "cannot use the cause sensor_delay"),
        (["--inverse-model", f"{diag}"], "cannot use the cause sensor_delay"),
    ]
    for options, needle in cases:
        err = one_line_exit_2(capsys, ["simulate", "case-ii", str(sim), *options,
                                       "--out", str(tmp_path / "o.h5")])
        assert needle in err, err
        assert not (tmp_path / "o.h5").exists()
    fit_with_part = tmp_path / "fit.h5"
    write_result(fit_with_part, {"x": {"a": [1.0]}}, {}, None, "fit")
    err = one_line_exit_2(capsys, ["simulate", "case-ii", str(sim), "--model",
                                   f"{fit_with_part}#base"])
    assert "a fit result holds one model" in err


def _simulate(tmp_path: Path, capsys, config: Path, *options: str) -> tuple[dict, dict]:
    write_pi(tmp_path / "synth-h2-ii.h5")
    assert main(["simulate", "case-ii", str(config), *options, "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)  # a run of a model file has its own name
    return summary, read_result(summary["out"])


def test_a_config_may_name_its_models(tmp_path: Path, capsys) -> None:
    # material: {from: ...} puts the model's parameters and its dynamic field into the
    # config the result stores, and records the file; inverse_material likewise.
    path = diagnose_file(tmp_path / "diagnose.h5")
    sim = write_config(tmp_path, material={"from": str(path)},
                       inverse_material={"from": f"{path}#base"})
    summary, tree = _simulate(tmp_path, capsys, sim)
    config = tree["config"]
    assert config["dynamic_loss"]["time_constant"] == TAU
    assert config["inverse_dynamic_loss"]["time_constant"] == 0.0
    assert config["material"]["coercive_field_mean"] == pytest.approx(537.86)
    assert config["inverse_material"]["coercive_field_mean"] == pytest.approx(572.27)
    digest = hashlib.sha256(path.read_bytes()).hexdigest()
    assert summary["model_source"] == f"{path}#extended" and summary["model_sha256"] == digest
    assert tree["@attrs"]["inverse_model_source"] == f"{path}#base"
    assert tree["@attrs"]["model_cause"] == "rate_dependence"
    # a named set works the same way
    named = write_config(tmp_path, material={"from": "terfenol-d"})
    summary, tree = _simulate(tmp_path, capsys, named)
    assert summary["model_kind"] == "named"
    assert tree["config"]["material"]["remanence"] == TERFENOL_D.remanence


def test_plant_model_and_inverse_model_name_the_same_references(tmp_path: Path,
                                                                capsys) -> None:
    # plant_model / inverse_model (top level, a reference or {from: REF}) are the
    # material / inverse_material references; --plant-model is --model.
    path = diagnose_file(tmp_path / "diagnose.h5")
    sim = write_config(tmp_path)
    cfg = yaml.safe_load(sim.read_text())
    cfg.update({"plant_model": str(path), "inverse_model": {"from": f"{path}#base"}})
    sim.write_text(yaml.safe_dump(cfg))
    summary, tree = _simulate(tmp_path, capsys, sim)
    assert tree["config"]["dynamic_loss"]["time_constant"] == TAU
    assert summary["inverse_model_source"] == f"{path}#base"
    summary, tree = _simulate(tmp_path, capsys, write_config(tmp_path), "--plant-model",
                              f"{path}#base")
    assert summary["model_source"] == f"{path}#base"


def test_bad_config_references_are_one_line_exit_2(tmp_path: Path, capsys) -> None:
    path = diagnose_file(tmp_path / "diagnose.h5")
    write_pi(tmp_path / "synth-h2-ii.h5")
    cases = [
        ({"material": {"from": str(path), "remanence": 1.0}}, "gives 'from' and 'remanence'"),
        ({"material": {"from": str(path)}, "dynamic_loss": {"time_constant": 1e-5}},
         "give one of them"),
        ({"material": {"from": str(tmp_path / "missing.h5")}}, "material.from"),
        ({"material": {"from": 3}}, "must be a file or a set name"),
        ({"dynamic_loss": {"time_constant": -1.0}}, "dynamic_loss.time_constant"),
        ({"plant_model": str(path), "material": {"remanence": 1.0}}, "not both"),
        ({"plant_model": {"file": str(path)}}, "must be a model reference"),
    ]
    for sections, needle in cases:
        sim = tmp_path / "sim.yaml"
        cfg = yaml.safe_load(write_config(tmp_path).read_text())
        cfg.update(sections)
        sim.write_text(yaml.safe_dump(cfg))
        err = one_line_exit_2(capsys, ["simulate", "case-ii", str(sim)])
        assert needle in err and str(sim) in err, err
    invert_cfg = tmp_path / "invert.yaml"
    invert_cfg.write_text(yaml.safe_dump({"material": {"from": str(path)}}))
    err = one_line_exit_2(capsys, ["invert", str(invert_cfg), "--out", str(tmp_path / "i.h5")])
    assert "cannot use rate dependence" in err and str(invert_cfg) in err


def test_study_discrepancy_runs_three_ways_and_reports_the_recovered_part(
        tmp_path: Path, capsys) -> None:
    # The rod with the diagnosed tau and the base inverse against both models matched:
    # on case ii the extension's inverse removes the extra peak error the dynamic
    # field causes.  Short 5 Hz reference and PI controllers (tests/test_cli_simulate);
    # the real designs and the 50 Hz stroke are in `make e2e`.
    path = diagnose_file(tmp_path / "diagnose.h5")
    for kind in ("h2", "hinf"):
        for design in ("ii", "iii"):
            write_pi(tmp_path / f"synth-{kind}-{design}.h5", kind)
    sim = write_config(tmp_path)
    study = tmp_path / "study.yaml"
    study.write_text(yaml.safe_dump({"simulate_config": str(sim),
                                     "discrepancy": {"high_frequency": "never",
                                                     "probes": 1}}))
    out = tmp_path / "study-discrepancy.h5"
    assert main(["study", "discrepancy", str(path), str(study), "--out", str(out),
                 "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    runs = summary["runs"]
    assert len(runs) == 3 * 3 * 2
    for run in runs:
        assert {"case", "controller", "plant", "inverse", "max_error_um",
                "rms_error_um"} <= set(run)
    assert {(r["plant"], r["inverse"]) for r in runs} == {
        ("extended", "base"), ("extended", "extended"), ("base", "base")}
    by = {(r["case"], r["controller"], r["plant"], r["inverse"]): r["max_error_um"]
          for r in runs}
    # case i never touches the material: all three ways are the same run
    assert len({v for k, v in by.items() if k[0] == "case-i" and k[1] == "h2"}) == 1
    assert 0.5 < summary["recovered"] <= 1.5
    # the compensation removes the dynamic field whole: after = the extended fit's static
    # part as rod and inverse, to round-off (what is left against the base promise is the
    # static refit)
    for g in summary["groups"]:
        if g["case"] == "case-ii":
            assert abs(g["dynamic_residual_um"]) < 1e-9
            assert g["static_refit_um"] == pytest.approx(
                g["after_max_error_um"] - g["promised_max_error_um"], abs=1e-9)
    assert summary["cause"] == "rate_dependence"
    assert summary["extended_model_source"] == f"{path}#extended"
    assert Path(summary["figures"][0]).stat().st_size > 0
    tree = read_result(out)
    assert tree["@attrs"]["study"] == "discrepancy"
    assert tree["@attrs"]["base_model_sha256"] == summary["base_model_sha256"]
    assert main(["report", str(tmp_path), "--out", str(tmp_path / "report.md")]) == 0
    report = (tmp_path / "report.md").read_text()
    assert "## Closed-loop cost of a diagnosed discrepancy" in report
    assert "rate_dependence" in report and "left by the compensation" in report


def test_study_discrepancy_needs_a_diagnose_result(tmp_path: Path, capsys) -> None:
    err = one_line_exit_2(capsys, ["study", "discrepancy"])
    assert "needs a 'hystctl diagnose' result" in err
    fit = tmp_path / "fit.h5"
    write_result(fit, {"x": {"a": [1.0]}}, {}, None, "fit")
    err = one_line_exit_2(capsys, ["study", "discrepancy", str(fit)])
    assert "#base" in err or "diagnose" in err
    err = one_line_exit_2(capsys, ["study", "delta-h", "a.yaml", "b.yaml"])
    assert "takes one CONFIG" in err


@pytest.fixture(scope="module")
def quick_fit(tmp_path_factory) -> Path:
    """``hystctl fit`` of its own synthetic data with the quick settings of
    tests/test_model_reference (16 x 16 relays, 200 samples a period)."""
    folder = tmp_path_factory.mktemp("fit")
    (folder / "fit.yaml").write_text(QUICK_FIT)
    assert main(["fit", str(folder / "fit.yaml"), "--out", str(folder / "fit.h5")]) == 0
    return folder / "fit.h5"


def test_study_round_trip_propagates_the_fit_uncertainty(quick_fit, tmp_path: Path,
                                                         capsys) -> None:
    # A quick fit of the synthetic Terfenol-D data (tests/test_model_reference) in the
    # short loop with PI controllers: the fitted model's peak must lie within the
    # propagated 95 % band of the generating set's (the full-size check is in
    # `make e2e`: 4 of 4 groups, |difference| <= 0.43 um).
    path = quick_fit
    capsys.readouterr()
    for kind in ("h2", "hinf"):
        for design in ("ii", "iii"):
            write_pi(tmp_path / f"synth-{kind}-{design}.h5", kind)
    study = tmp_path / "study.yaml"
    study.write_text(yaml.safe_dump({"simulate_config": str(write_config(tmp_path)),
                                     "round_trip": {"cases": ["case-ii"]}}))
    out = tmp_path / "study-round-trip.h5"
    assert main(["study", "round-trip", str(path), str(study), "--out", str(out),
                 "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["groups_total"] == 2
    assert set(summary["propagated"]) == {"chi", "M_irr", "Hc_bar", "b", "b_bar"}
    for g in summary["groups"]:
        assert g["uncertainty_um"] > 0 and g["worst_case_um"] >= g["uncertainty_um"]
        assert g["consistent"], g
    # 2 controllers x (truth, fit, 5 quantities x 2 ends)
    assert len(summary["runs"]) == len(read_result(out)["rows"]["case"]) == 2 * 12
    assert summary["model_sha256"] == hashlib.sha256(path.read_bytes()).hexdigest()
    capsys.readouterr()
    assert main(["report", str(tmp_path), "--out", str(tmp_path / "report.md")]) == 0
    assert "## Round trip: fitted model against the generating set" in (
        tmp_path / "report.md").read_text()


def test_study_round_trip_needs_a_fit_of_generated_data(tmp_path: Path, capsys) -> None:
    measured = tmp_path / "fit.h5"
    write_result(measured, {"fit_data": {"00": {"@attrs": {"source": "loops/a.csv"}}},
                            "model": {"@attrs": {}}}, {"quadrature": {}}, None, "fit")
    err = one_line_exit_2(capsys, ["study", "round-trip", str(measured)])
    assert "not generated" in err


@pytest.mark.slow
def test_a_real_diagnosis_drives_the_discrepancy_study(tmp_path: Path, capsys) -> None:
    # The layout the fast tests write by hand, here written by hystctl diagnose itself
    # on a generated rate-dependent set (the make e2e set, seed 7): the diagnosis
    # accepts rate_dependence and the study reads both models from its result.
    from hystctl.diagnosis.synthetic import SyntheticSpec, generate
    from hystctl.io.data import write_experiment

    data = tmp_path / "data"
    data.mkdir()
    for e in generate(SyntheticSpec(effect="rate_dependence", seed=7, noise="ar1")).experiments:
        write_experiment(data / f"{e.name}.csv", e)
    assert main(["diagnose", str(data), "--out", str(tmp_path / "diag")]) == 0
    capsys.readouterr()
    diag = tmp_path / "diag" / "diagnose.h5"
    model = read_model(diag, "simulate")
    assert model.cause == "rate_dependence" and model.dynamic_loss.time_constant > 0
    for kind in ("h2", "hinf"):
        for design in ("ii", "iii"):
            write_pi(tmp_path / f"synth-{kind}-{design}.h5", kind)
    study = tmp_path / "study.yaml"
    study.write_text(yaml.safe_dump({"simulate_config": str(write_config(tmp_path)),
                                     "discrepancy": {"high_frequency": "never"}}))
    assert main(["study", "discrepancy", str(diag), str(study), "--out",
                 str(tmp_path / "disc.h5"), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["cause"] == "rate_dependence"
    assert summary["recovered"] is not None and summary["recovered"] > 0.5


def test_study_discrepancy_leaves_a_sensor_artefact_out_of_the_rod(tmp_path: Path,
                                                                   capsys) -> None:
    # A sensor delay describes the B-H measurement: the extended rod is the rest of the
    # fit (its static part), and the summary says what was left out.  A cause the loop
    # cannot run at all (thermal) is one line.
    for kind in ("h2", "hinf"):
        for design in ("ii", "iii"):
            write_pi(tmp_path / f"synth-{kind}-{design}.h5", kind)
    study = tmp_path / "study.yaml"
    study.write_text(yaml.safe_dump({"simulate_config": str(write_config(tmp_path)),
                                     "discrepancy": {"probes": 0,
                                                     "cases": ["case-ii"]}}))
    delay = diagnose_file(tmp_path / "delay.h5", "sensor_delay", {"delay": 1e-4})
    assert main(["study", "discrepancy", str(delay), str(study), "--out",
                 str(tmp_path / "d.h5"), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["dropped_from_rod"] == ["sensor_delay"]
    assert summary["extended_model_dropped"] == "sensor_delay"
    thermal = diagnose_file(tmp_path / "thermal.h5", "thermal_relaxation",
                            {"thermal_energy_density": 1.0})
    err = one_line_exit_2(capsys, ["study", "discrepancy", str(thermal), str(study)])
    assert "thermal" in err and "needs an extension the closed loop can run" in err
