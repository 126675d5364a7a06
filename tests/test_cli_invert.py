"""``hystctl invert`` (Figure 7): the command, its bad inputs, and the paper's < 1 % claim."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from hystctl.cli import main
from hystctl.errors import ConfigError
from hystctl.experiments.invert import InverseSettings, InvertConfig, TargetSignal, run_invert
from hystctl.io.hdf5 import read_result
from hystctl.models.parameters import QuadratureSettings

REPO = Path(__file__).resolve().parents[1]

SMALL_YAML = """\
material: terfenol-d
quadrature: {coercive_points: 8, interaction_points: 8, points_per_panel: 4}
signal: {amplitude: 4.0e5, frequency: 1.0, sample_rate: 200.0, duration: 1.0}
inverse: {field_step: 20.0}
"""


def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "invert.yaml"
    path.write_text(text)
    return path


def test_invert_command_writes_result_and_figure(tmp_path: Path, capsys) -> None:
    out = tmp_path / "res" / "invert.h5"
    code = main(["invert", str(_write(tmp_path, SMALL_YAML)), "--out", str(out), "--json"])
    assert code == 0
    summary = json.loads(capsys.readouterr().out)
    for name in ("algorithm1", "exact"):
        assert set(summary[name]) >= {
            "max_abs_error_A_per_m", "max_rel_error", "rms_abs_error_A_per_m"
        }
    for key in ("jump_bound_A_per_m", "field_step_A_per_m", "speedup_exact_vs_algorithm1"):
        assert key in summary
    assert summary["field_step_A_per_m"] == 20.0
    assert out.exists() and out.with_suffix(".png").exists()
    tree = read_result(out)
    assert tree["config"]["inverse"]["field_step"] == 20.0
    assert tree["@attrs"]["command"] == "invert"
    # the stored error is the forward model minus the target
    d = tree["exact"]["magnetization"] - tree["target_magnetization"]
    np.testing.assert_allclose(tree["exact"]["error"], d, rtol=0, atol=1e-9)
    assert np.max(np.abs(d)) == pytest.approx(summary["exact"]["max_abs_error_A_per_m"])


def test_shipped_config_loads() -> None:
    from hystctl.io.config import load_config

    cfg = load_config(InvertConfig, REPO / "configs" / "invert.yaml")
    # Figure 7: 1 Hz, 4e5 A/m, Delta-H = 2; 64 x 64 quadrature so that the largest relay
    # jump (0.99 % of 4e5 A/m) lets the paper's "under 1 %" be reached (see below).
    assert (cfg.signal.frequency, cfg.signal.amplitude, cfg.inverse.field_step) == (1.0, 4e5, 2.0)
    assert (cfg.quadrature.coercive_points, cfg.quadrature.interaction_points) == (64, 64)


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        (SMALL_YAML.replace("field_step: 20.0", "field_step: -2.0"), "field_step"),
        (SMALL_YAML.replace("field_step: 20.0", "field_step: 0"), "field_step"),
        (SMALL_YAML.replace("duration: 1.0", "duratoin: 1.0"), "duratoin"),
        (SMALL_YAML.replace("sample_rate: 200.0", "sample_rate: 1.5"), "sample_rate"),
        (SMALL_YAML.replace("amplitude: 4.0e5", "amplitude: big"), "amplitude"),
        (SMALL_YAML.replace("terfenol-d", "unobtainium"), "unobtainium"),
        ("signal: [1, 2\n", "malformed YAML"),
    ],
)
def test_bad_config_one_line_exit_2(tmp_path: Path, capsys, text: str, needle: str) -> None:
    out = tmp_path / "invert.h5"
    code = main(["invert", str(_write(tmp_path, text)), "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2
    assert err.count("\n") == 1 and needle in err
    assert not out.exists() and not list(tmp_path.glob("invert.h5*"))


def test_missing_config_file(tmp_path: Path, capsys) -> None:
    assert main(["invert", str(tmp_path / "nope.yaml"), "--out", str(tmp_path / "x.h5")]) == 2
    assert "not found" in capsys.readouterr().err


def test_physical_checks_in_dataclasses() -> None:
    with pytest.raises(ConfigError, match="field_step"):
        InverseSettings(field_step=-1.0)
    with pytest.raises(ConfigError, match="sample_rate"):
        TargetSignal(frequency=10.0, sample_rate=15.0)


def test_figure7_relative_error_under_one_percent() -> None:
    # Paper, Section 2.2 / Figure 7: Algorithm 1 with Delta-H = 2 on a 1 Hz,
    # 4e5 A/m sine gives relative errors under 1 %.  The max error of any
    # inverse of the discretized model (14) is set by its largest relay jump
    # (tests/test_inverse.py), which at 32 x 32 points is 3.2 % of 4e5 A/m;
    # with 64 x 64 points it is 0.99 %, and there both inverses meet the claim.
    # 1.25 s covers the initial curve and the descending major branch.
    cfg = InvertConfig(
        quadrature=QuadratureSettings(coercive_points=64, interaction_points=64),
        signal=TargetSignal(duration=1.25),
    )
    res = run_invert(cfg)
    assert res.jump_bound / res.amplitude < 0.01
    s = res.summary()
    assert s["algorithm1"]["max_rel_error"] < 0.01
    assert s["exact"]["max_rel_error"] < 0.01
    # the exact inverse is at least as accurate as Algorithm 1
    assert s["exact"]["max_abs_error_A_per_m"] <= s["algorithm1"]["max_abs_error_A_per_m"]


def test_figure7_at_32_points_rms_under_one_percent_max_within_jump() -> None:
    # The 32 x 32 default quadrature: RMS d under 1 % of 4e5 A/m for both
    # inverses; the max is bounded by the jump (exact: by half of it).
    res = run_invert(InvertConfig(signal=TargetSignal(duration=1.25)))
    s = res.summary()
    for name in ("algorithm1", "exact"):
        assert s[name]["rms_abs_error_A_per_m"] / res.amplitude < 0.01
        assert s[name]["max_abs_error_A_per_m"] <= res.jump_bound * (1 + 1e-9)
    assert s["exact"]["max_abs_error_A_per_m"] <= res.exact_error_bound * (1 + 1e-9)
