"""``--model PATH``: a fit result's model drives invert, simulate and study (issue 12, item 1).

The fit result stores the fitted HEMParameters field by field (group ``model``);
:func:`hystctl.results.fit.read_model` gives them back, and every result that
used them records the file and its SHA-256.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import h5py
import pytest
import yaml

from hystctl.cli import main
from hystctl.experiments.fit import FitConfig, run_fit, synthetic_experiments
from hystctl.io.config import load_config
from hystctl.io.hdf5 import read_result, write_result
from hystctl.results import fit as fit_result
from tests.test_cli_invert import SMALL_YAML
from tests.test_cli_simulate import write_config, write_pi

QUICK_FIT = """\
quadrature: {coercive_points: 16, interaction_points: 16}
synthetic: {samples_per_period: 200}
fit: {profile_points: 3, search_points: 4, resolution_check: 0}
"""


@pytest.fixture(scope="module")
def fitted(tmp_path_factory) -> tuple[Path, object]:
    """A quick fit of the synthetic Terfenol-D data, written as ``hystctl fit`` writes it."""
    folder = tmp_path_factory.mktemp("fit")
    cfg = folder / "fit.yaml"
    cfg.write_text(QUICK_FIT)
    config = load_config(FitConfig, cfg)
    exps = synthetic_experiments(config)
    result = run_fit(config, exps[:1], exps[1:], seed=config.synthetic.seed)
    return fit_result.write(folder / "fit.h5", result, config, config.synthetic.seed), result


def test_read_model_gives_back_the_fitted_parameters(fitted) -> None:
    # Reference: the FitRunResult the file was written from; HDF5 attributes store
    # float64 exactly, so the parameters come back bit for bit.
    path, result = fitted
    model = fit_result.read_model(path)
    assert model.params == result.parameters
    assert model.quadrature.coercive_points == 16
    assert model.sha256 == hashlib.sha256(path.read_bytes()).hexdigest()


def test_invert_with_a_fitted_model_records_its_source(fitted, tmp_path: Path,
                                                       capsys) -> None:
    path, result = fitted
    cfg = tmp_path / "invert.yaml"
    cfg.write_text(SMALL_YAML)
    out = tmp_path / "invert.h5"
    assert main(["invert", str(cfg), "--model", str(path), "--out", str(out), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    digest = hashlib.sha256(path.read_bytes()).hexdigest()
    assert summary["model_source"] == str(path) and summary["model_sha256"] == digest
    attrs = read_result(out)["@attrs"]
    assert attrs["model_sha256"] == digest
    assert json.loads(attrs["material_json"])["remanence"] == result.parameters.remanence


def _simulate(tmp_path: Path, capsys, case: str, design: str, *options: str):
    """(JSON summary, result tree) of ``hystctl simulate`` on the short config with a PI."""
    cfg = write_config(tmp_path)
    write_pi(tmp_path / f"synth-h2-{design}.h5")
    assert main(["simulate", case, str(cfg), *options, "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)  # a run of a model file has its own name
    return summary, read_result(summary["out"])


def test_simulate_with_a_fitted_model_runs_the_fitted_rod(fitted, tmp_path: Path,
                                                          capsys) -> None:
    path, result = fitted
    summary, tree = _simulate(tmp_path, capsys, "case-iii", "iii", "--model", str(path))
    assert summary["model_source"] == str(path)
    assert tree["@attrs"]["model_sha256"] == summary["model_sha256"]
    stored = tree["config"]["material"]
    assert stored["remanence"] == result.parameters.remanence  # the rod is the fitted one
    inverse = tree["model"]["@attrs"]["inverse_material"]
    inverse = json.loads(inverse) if isinstance(inverse, str) else inverse
    assert inverse["remanence"] == stored["remanence"]  # and the inverse follows it


def _fit_without_model_group(fitted, tmp_path: Path) -> Path:
    path, _ = fitted
    old = tmp_path / "old-fit.h5"
    old.write_bytes(path.read_bytes())
    with h5py.File(old, "a") as f:
        del f["model"]
    return old


@pytest.mark.parametrize("command", [["invert"], ["simulate", "case-iii"],
                                     ["study", "delta-h"]])
def test_bad_model_files_are_one_line_exit_2(fitted, tmp_path: Path, capsys,
                                             command: list[str]) -> None:
    from tests.test_hostile_input import one_line_exit_2

    foreign = write_result(tmp_path / "synth.h5", {"x": {"a": [1.0, 2.0]}}, {}, None,
                           "synth --h2 --case ii")
    cases = [
        (foreign, "not a model (written by 'synth --h2 --case ii')"),
        (_fit_without_model_group(fitted, tmp_path), "no group 'model'"),
        (tmp_path / "missing.h5", "missing.h5"),
    ]
    sim = write_config(tmp_path)
    extra = {"invert": [], "simulate": [str(sim)], "study": []}[command[0]]
    if command[0] == "study":
        study = tmp_path / "study.yaml"
        study.write_text(yaml.safe_dump({"simulate_config": str(sim)}))
        extra = [str(study)]
    for path, needle in cases:
        err = one_line_exit_2(capsys, [*command, *extra, "--model", str(path),
                                       "--out", str(tmp_path / "out.h5")])
        assert needle in err and str(path) in err, err
        assert not (tmp_path / "out.h5").exists()


def test_plant_and_inverse_models_may_differ(fitted, tmp_path: Path, capsys) -> None:
    # --inverse-model: the rod stays the config's (Terfenol-D), the inverse filter is
    # built from the fit; each file is recorded under its own keys.
    path, result = fitted
    summary, tree = _simulate(tmp_path, capsys, "case-ii", "ii", "--inverse-model", str(path))
    assert summary["inverse_model_source"] == str(path) and "model_source" not in summary
    assert tree["@attrs"]["inverse_model_sha256"] == summary["inverse_model_sha256"]
    assert tree["config"]["inverse_material"]["remanence"] == result.parameters.remanence
    assert tree["config"]["material"]["remanence"] != result.parameters.remanence


def test_bad_inverse_model_is_one_line_exit_2(tmp_path: Path, capsys) -> None:
    from tests.test_hostile_input import one_line_exit_2

    foreign = write_result(tmp_path / "inv.h5", {"x": {"a": [1.0]}}, {}, None, "invert")
    err = one_line_exit_2(capsys, ["simulate", "case-ii", str(write_config(tmp_path)),
                                   "--inverse-model", str(foreign)])
    assert "not a model (written by 'invert')" in err
