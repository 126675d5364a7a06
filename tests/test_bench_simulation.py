"""``make bench``'s closed-loop timing: it times the real design, never a stand-in."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from bench import bench_simulation
from hystctl.experiments.report import build_report

REPO = Path(__file__).resolve().parents[1]


def test_fresh_checkout_synthesizes_the_case_ii_design(tmp_path: Path,
                                                       monkeypatch: pytest.MonkeyPatch) -> None:
    # A fresh checkout: configs/ but no results/ (no make synth).  The bench must time the
    # H2 case ii design, synthesized with the hystctl synth orchestration, and say so.
    shutil.copytree(REPO / "configs", tmp_path / "configs")
    monkeypatch.chdir(tmp_path)
    ctrl, source = bench_simulation._controller()
    assert source.startswith("synthesized in-process (h2, case ii, configs/synth.yaml")
    assert ctrl.kind == "h2" and ctrl.A.shape[0] > 2  # the weighted design, not a PI law


def test_report_quotes_the_speed_only_for_a_recorded_synthesized_controller() -> None:
    timed = {"case_ii_realtime_factor": 400.0, "case_ii_us_per_sample": 0.12}
    old = build_report({}, {}, make_all_seconds=None, bench=timed, config_notes={})
    assert "400x" not in old and "no real-time factor" in old
    real = dict(timed, controller_kind="h2", controller_states=32,
                controller_source="results/synth-h2-ii.h5")
    text = build_report({}, {}, make_all_seconds=None, bench=real, config_notes={})
    assert "400x faster than real time" in text and "32 states" in text
