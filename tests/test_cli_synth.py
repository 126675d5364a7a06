"""``hystctl synth``: the command, its HDF5 / PNG / JSON outputs and bad inputs."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from hystctl.cli import main
from hystctl.io.controller import read_controller
from hystctl.io.hdf5 import read_result
from hystctl.transducer import PAPER_TRANSDUCER

REPO = Path(__file__).resolve().parents[1]


def test_synth_hinf_writes_everything(tmp_path: Path, capsys) -> None:
    out = tmp_path / "r" / "synth-hinf-ii.h5"
    code = main(["synth", "--hinf", str(REPO / "configs" / "synth.yaml"), "--case", "case-ii",
                 "--out", str(out), "--json"])
    assert code == 0
    s = json.loads(capsys.readouterr().out)
    assert s["kind"] == "hinf" and s["case"] == "ii" and s["stable"] is True
    assert s["closed_loop_hinf"] <= s["gamma"]
    assert s["states"] == {"entrywise": 71, "entrywise_minimal": 32, "interconnection": 32,
                           "interconnection_minimal": 32}
    for key in ("closed_loop_h2", "margins", "S_1hz", "S_60hz", "Sd_attenuation_0_350_db",
                "max_Sd_over_P_0_350_db", "Sd_attenuated_below_hz", "max_Sd_0_350_db"):
        assert key in s
    assert out.with_suffix(".png").stat().st_size > 0
    tree = read_result(out)
    assert tree["controller"]["@attrs"]["kind"] == "hinf"
    assert tree["controller"]["@attrs"]["gamma"] == pytest.approx(s["gamma"])
    for group in ("plant", "frequency_response", "assumptions", "riccati", "gamma_search"):
        assert group in tree
    assert tree["config"]["weights"]["error"]["pole"] == 1e-8
    assert "config_hash" in tree["@attrs"]
    # The reader engineer D uses; |S(1 Hz)| recomputed from the stored K must match.
    K = read_controller(out)
    P = PAPER_TRANSDUCER.frequency_response(np.array([1.0]))
    S1 = abs(1 / (1 + P[0] * K.frequency_response([1.0])[0, 0, 0]))
    assert S1 == pytest.approx(s["S_1hz"], rel=1e-9)


def _bad(tmp_path: Path, capsys, yaml_text: str, *extra: str) -> str:
    cfg = tmp_path / "bad.yaml"
    cfg.write_text(yaml_text)
    out = tmp_path / "bad.h5"
    code = main(["synth", *(extra or ("--h2",)), str(cfg), "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2
    assert err.count("\n") == 1 and err.startswith("hystctl: error:")
    assert "Traceback" not in err and "internal error" not in err
    assert not out.exists() and not out.with_suffix(".png").exists()
    assert not list(tmp_path.glob("bad.h5.*"))  # no temporary left behind
    return err


@pytest.mark.parametrize("yaml_text, pattern", [
    ("weights: {reference: {bandwidth: -1.0}}\n", "weights.reference.bandwidth"),
    ("weights: {sensor_tone: {order: 0}}\n", "weights.sensor_tone.order"),
    ("weights: {sensor_noise: {gain: 0.0}}\n", "A3"),
    ("weights: {error: {pole: 0.0}}\n", "A2"),
    ("weights: {bogus: 1}\n", "unknown key 'weights.bogus'"),
    # Unrealizable specs that pass the sign / order checks (once exit 1 with "internal
    # error: ValueError: balanced realization needs a stable / minimal system").
    ("weights: {sensor_tone: {bandwidth: 1.0e-6}}\n", "weights.sensor_tone.bandwidth"),
    ("weights: {sensor_tone: {order: 12, ripple: 50}}\n", "weights.sensor_tone.order"),
    ("weights: {reference: {order: 12}}\n", "weights.reference.order"),
    ("weights: {sensor_noise: {cutoff: 1.0e8}}\n", "weights.sensor_noise.cutoff"),
    ("weights: {disturbance_ii: {cutoff: 1.0e-4, order: 12}}\n",
     "weights.disturbance_ii.cutoff"),
])
def test_bad_input(tmp_path: Path, capsys, yaml_text: str, pattern: str) -> None:
    assert pattern in _bad(tmp_path, capsys, yaml_text)


def test_bad_input_case_iii_weight(tmp_path: Path, capsys) -> None:
    err = _bad(tmp_path, capsys, "weights: {disturbance_iii: {cutoff: 1.0e-9}}\n",
               "--h2", "--case", "case-iii")
    assert "weights.disturbance_iii.cutoff" in err


def test_infeasible_gamma_range(tmp_path: Path, capsys) -> None:
    err = _bad(tmp_path, capsys, "synthesis: {gamma_max: 0.01}\n", "--hinf")
    assert "infeasible gamma range" in err


def test_plot_failure_leaves_no_partial_result(tmp_path: Path, capsys, monkeypatch) -> None:
    # The figure is drawn before the HDF5 is written: a plotting failure must leave
    # neither the .h5 nor the .png (nor a temporary) behind.
    import hystctl.figures.control as figures

    def broken(*args, **kwargs):
        raise RuntimeError("plotting failed")

    monkeypatch.setattr(figures, "plot_synthesis", broken)
    out = tmp_path / "p.h5"
    code = main(["synth", "--h2", "--out", str(out)])
    capsys.readouterr()
    assert code != 0
    assert list(tmp_path.iterdir()) == []


def test_needs_exactly_one_kind(tmp_path: Path, capsys) -> None:
    err = _bad(tmp_path, capsys, "{}\n", "--h2", "--hinf")
    assert "exactly one" in err


def test_reference_weight_recentred_from_config(tmp_path: Path, capsys) -> None:
    # Engineer D's use: W_r at 50 Hz (3000 rpm) from config.  W_e ~ gamma_e / s is 50x
    # smaller at 50 Hz than at 1 Hz, so gamma_e is raised 50x to keep the same emphasis;
    # the dip of |S| must then sit at 50 Hz (measured 0.0066 at 1 Hz in the default).
    cfg = tmp_path / "w50.yaml"
    cfg.write_text("weights:\n  reference: {center: 50.0, bandwidth: 2.0}\n"
                   "  error: {gain: 9.0e7}\n")
    out = tmp_path / "w50.h5"
    assert main(["synth", "--h2", str(cfg), "--out", str(out), "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    K = read_controller(out)
    f = np.array([50.0])
    P = PAPER_TRANSDUCER.frequency_response(f)
    S50 = abs(1 / (1 + P[0] * K.frequency_response(f)[0, 0, 0]))
    assert S50 < 0.05 and s["stable"] is True
    assert read_result(out)["config"]["weights"]["reference"]["center"] == 50.0
