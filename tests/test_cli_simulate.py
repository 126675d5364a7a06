"""``hystctl simulate``: outputs, HDF5 layout, and one-line errors with exit code 2.

These runs use a short reference (5 Hz stroke, 0.6 s), the 16 x 16 quadrature, and a
PI controller written to a synth-style HDF5 file, so each takes well under a second.
The runs with the synthesized H2 / H-infinity controllers are the slow test at the end.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from hystctl.cli import main
from hystctl.control.controller import Controller
from hystctl.io.controller import controller_tree
from hystctl.io.hdf5 import read_result, write_result
from hystctl.results.simulate import read_closed_loop_result

SHORT = {
    "reference": {"ramp_start": 0.02, "ramp_end": 0.12, "milling_start": 0.2, "end_time": 0.6,
                  "stroke_frequency": 5.0},
    "quadrature": {"coercive_points": 16, "interaction_points": 16},
    # small ensembles and a short settling cap keep the checked runs cheap here
    "checks": {"ensemble_members": 4, "settle_max_periods": 12, "settle_window": 4},
}


def write_config(tmp_path: Path, **overrides: dict) -> Path:
    cfg = {k: dict(v) for k, v in SHORT.items()}
    for section, values in overrides.items():
        cfg.setdefault(section, {}).update(values)
    cfg["controllers"] = {"results_dir": str(tmp_path)}
    path = tmp_path / "sim.yaml"
    path.write_text(yaml.safe_dump(cfg))
    return path


def write_pi(path: Path, kind: str = "h2", sign: float = 1.0, inputs: int = 1) -> Path:
    ki = 3e12
    kp = ki / (2 * np.pi * 100.0)
    c = Controller.from_matrices(A=np.zeros((1, 1)), B=np.ones((1, 1)), C=[[sign * ki]],
                   D=sign * kp * np.ones((1, 1)), kind=kind, gamma=1.0)
    tree = controller_tree(c)
    if inputs != 1:  # a file no Controller writes: more inputs than its structure reads
        tree["B"], tree["D"] = np.ones((1, inputs)), sign * kp * np.ones((1, inputs))
    write_result(path, {"controller": tree}, {"test": "pi"}, None, "test")
    return path


def test_simulate_writes_result_figures_and_json(tmp_path: Path,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    cfg = write_config(tmp_path)
    write_pi(tmp_path / "synth-h2-ii.h5")  # found through controllers.results_dir
    code = main(["simulate", "case-ii", str(cfg), "--json"])
    assert code == 0
    summary = json.loads(capsys.readouterr().out)
    for key in ("max_error_um", "rms_error_um", "meets_tolerance", "hold_max_error_um",
                "unstable"):
        assert key in summary
    assert summary["unstable"] is False
    assert summary["controller_source"].endswith("synth-h2-ii.h5")
    out = tmp_path / "sim-case-ii-h2.h5"
    tree = read_result(out)
    series = tree["series"]
    n = int(0.6 * 20_000) + 1
    for name in ("t", "r", "y", "e", "u", "H", "M", "d"):
        assert series[name].shape == (n,)
    np.testing.assert_allclose(series["e"], series["r"] - series["y"])
    assert tree["metrics"]["@attrs"]["max_error_um"] == pytest.approx(summary["max_error_um"])
    assert tree["@attrs"]["case"] == "case-ii" and tree["@attrs"]["unstable"] == 0
    assert set(tree["controller"]) >= {"A", "B", "C", "D"}
    assert tree["config"]["loop"]["control_rate"] == 20_000.0
    assert (tmp_path / "sim-case-ii-h2.png").stat().st_size > 0
    assert (tmp_path / "sim-case-ii-h2-loops.png").stat().st_size > 0
    back = read_closed_loop_result(out)  # the reader returns the same dataclass
    assert back.case == "case-ii" and back.metrics.max_error_um == summary["max_error_um"]
    np.testing.assert_array_equal(back.M, series["M"])
    # The halved-step check is stored (JSON and HDF5) and agrees with its own numbers.
    conv = tree["convergence"]["@attrs"]
    assert conv["halved_step_rate"] == 40_000.0
    assert summary["halved_step_change"] == pytest.approx(conv["relative_change"])
    assert summary["converged"] is (conv["relative_change"] <= 0.05)
    assert back.convergence.halved_step_max_error_um == conv["halved_step_max_error_um"]


def test_halved_step_check_matches_an_independent_run_at_twice_the_rate(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # The stored change must be what a separate run at 40 kHz gives, and the label must
    # follow the threshold: with a threshold below the measured change it reads NOT
    # converged (a run labelled converged over the threshold is the bug this guards).
    from hystctl.experiments.simulate import SimulateConfig, run_simulation
    from hystctl.io.config import load_config
    from hystctl.io.controller import read_controller

    cfg_path = write_config(tmp_path)
    ctrl = read_controller(write_pi(tmp_path / "synth-h2-ii.h5"))
    assert main(["simulate", "case-ii", str(cfg_path), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    cfg = load_config(SimulateConfig, cfg_path)
    fine = run_simulation(dataclasses.replace(
        cfg, loop=dataclasses.replace(cfg.loop, control_rate=40_000.0)), "case-ii", ctrl)
    expected = abs(summary["max_error_um"] - fine.metrics.max_error_um) / \
        fine.metrics.max_error_um
    assert summary["halved_step_change"] == pytest.approx(expected, rel=1e-12)
    assert expected > 1e-4  # a real difference, so the threshold below can sit under it
    strict = write_config(tmp_path, checks={"convergence_threshold": expected / 2})
    assert main(["simulate", "case-ii", str(strict), "--json"]) == 0
    captured = json.loads(capsys.readouterr().out)
    assert captured["converged"] is False and captured["convergence_measured"] is True
    assert main(["simulate", "case-ii", str(strict)]) == 0
    assert "NOT CONVERGED" in capsys.readouterr().out


def test_unstable_run_exits_3_and_flags_the_partial_result(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    cfg = write_config(tmp_path)
    ctrl = write_pi(tmp_path / "bad.h5", sign=-1.0)
    out = tmp_path / "unstable.h5"
    code = main(["simulate", "case-iii", str(cfg), "--controller-file", str(ctrl), "--out",
                 str(out), "--json"])
    captured = capsys.readouterr()
    assert code == 3
    assert json.loads(captured.out)["unstable"] is True
    assert captured.err.count("\n") == 1 and "unstable" in captured.err
    tree = read_result(out)
    assert tree["@attrs"]["unstable"] == 1
    assert tree["series"]["t"][-1] < 0.3


@pytest.mark.parametrize(
    "argv, overrides, fragment",
    [
        (["case-iv"], {}, "unknown case 'case-iv'"),
        (["case-i", "--controller", "lqg"], {}, "unknown controller kind 'lqg'"),
        (["case-i"], {"reference": {"ramp_end": 0.3}}, "timings overlap"),
        (["case-i"], {"loop": {"control_rate": 1000.0}}, "below twice the plant's"),
        (["case-i"], {"loop": {"control_rate": 2600.0}}, "too large for a stable sampled loop"),
        (["case-i"], {"loop": {"contol_rate": 1000.0}}, "unknown key 'loop.contol_rate'"),
    ],
)
def test_bad_input_is_one_line_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                      argv: list[str], overrides: dict, fragment: str) -> None:
    cfg = write_config(tmp_path, **overrides)
    write_pi(tmp_path / "synth-h2-ii.h5")
    code = main(["simulate", argv[0], str(cfg), *argv[1:]])
    err = capsys.readouterr().err
    assert code == 2
    assert err.count("\n") == 1 and fragment in err, err


def test_controller_dimension_mismatch_is_exit_2(tmp_path: Path,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    cfg = write_config(tmp_path)
    ctrl = write_pi(tmp_path / "two.h5", inputs=2)
    assert main(["simulate", "case-i", str(cfg), "--controller-file", str(ctrl)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "2 input(s)" in err


def test_controller_file_of_another_kind_is_exit_2(tmp_path: Path,
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    # An H2 file run as --controller hinf would be written and reported as H-infinity.
    cfg = write_config(tmp_path)
    ctrl = write_pi(tmp_path / "h2.h5", kind="h2")
    out = tmp_path / "sim.h5"
    assert main(["simulate", "case-i", str(cfg), "--controller", "hinf", "--controller-file",
                 str(ctrl), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "holds a h2 controller but --controller hinf" in err
    assert not out.exists()
    assert main(["simulate", "case-i", str(cfg), "--controller", "h2", "--controller-file",
                 str(ctrl), "--out", str(out)]) == 0


@pytest.mark.slow
def test_six_paper_runs_with_synthesized_controllers() -> None:
    # The Section 4 runs with the H2 and H-infinity designs of hystctl synth (configs/
    # synth.yaml), synthesized in-process, case iii with its own design.  The bar is the
    # paper's published outcome (Section 4, Figures 15, 16, 20, 21): cases i and ii stay
    # within the 2 um tolerance; (Figures 19, 23): case iii, with hysteresis left
    # uncompensated, fails it ("errors of between 6 and 7 um ... also exceed the 2 um
    # tolerance").  Only pass / fail is asserted for case iii, plus "clearly above 2 um"
    # (> 1.5 x the tolerance): its size depends on the bias point, scale factor and weight
    # gains the paper does not give (README).  It must be a stable run, not a divergence.
    # Convergence with the real controllers: every run carries its halved-step check
    # (run_checked_simulation, as hystctl simulate does); cases i and ii must meet the
    # issue's 5 %, and no run may be labelled converged over its threshold.
    import math

    from hystctl.experiments.simulate import SimulateConfig, run_checked_simulation
    from hystctl.experiments.synth import SynthConfig, run_synth
    from hystctl.io.config import load_config

    synth = load_config(SynthConfig, Path(__file__).resolve().parents[1] / "configs/synth.yaml")
    cfg = SimulateConfig()
    for kind in ("h2", "hinf"):
        k2 = run_synth(synth, kind, "ii").synthesis.controller
        for case in ("case-i", "case-ii"):
            res = run_checked_simulation(cfg, case, k2)
            assert not res.unstable and res.metrics.meets_tolerance, (kind, case)
            assert res.convergence.converged, (kind, case, res.convergence.relative_change)
        k3 = run_synth(synth, kind, "iii").synthesis.controller
        res = run_checked_simulation(cfg, "case-iii", k3)
        assert not res.unstable, kind
        conv = res.convergence
        assert conv.measured and math.isfinite(conv.relative_change)
        # the verdict against the change of the run's own peak (its metrics) to the
        # stored twice-the-rate peak, not against the stored change
        peak, fine = res.metrics.max_error_um, conv.halved_step_max_error_um
        assert conv.max_error_um == peak and fine > 0.0
        assert math.isclose(conv.relative_change, abs(peak - fine) / fine, rel_tol=1e-12)
        assert conv.converged == (abs(peak - fine) / fine <= conv.threshold)
        # the verdict: the run's own where converged, else its ensemble's (all members
        # must agree); either way case iii fails, clearly above the tolerance
        assert res.verdict == "fail", (kind, res.metrics.max_error_um)
        if conv.converged:
            assert res.ensemble is None and not res.metrics.meets_tolerance
            assert res.metrics.max_error_um > 1.5 * res.metrics.tolerance_um, kind
        else:
            assert res.ensemble.n >= 32 and not np.any(res.ensemble.meets_tolerance)
            assert res.ensemble.stats()["median"] > 1.5 * res.metrics.tolerance_um, kind


def test_missing_controller_is_synthesized_in_process(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # No synth-h2-ii.h5 in the results folder: simulate calls the synthesis orchestration
    # with configs/synth.yaml and records where the controller came from.
    cfg = write_config(tmp_path)
    data = yaml.safe_load(cfg.read_text())
    data["controllers"]["synth_config"] = str(
        Path(__file__).resolve().parents[1] / "configs" / "synth.yaml")
    cfg.write_text(yaml.safe_dump(data))
    assert main(["simulate", "case-i", str(cfg), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["controller_source"].startswith("synthesized in-process (h2, case ii")
    tree = read_result(tmp_path / "sim-case-i-h2.h5")
    assert tree["controller"]["A"].shape[0] > 2  # the weighted design, not a stand-in
