"""The settled (periodic steady-state) metric and the ensembles of non-converged runs.

Synthetic error signals with a known answer test the settling rule; short PI-loop
runs (tests/test_closed_loop.py's controller, 5 Hz stroke) test the orchestration
and the stored results.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest

from hystctl.cli import main
from hystctl.errors import ConfigError
from hystctl.experiments.simulate import RunChecks, run_checked_simulation, run_ensemble
from hystctl.results.simulate import read_closed_loop_result
from hystctl.simulation.closed_loop import roundoff_spread, step_convergence
from hystctl.simulation.ensemble import Ensemble, member_setups
from hystctl.simulation.reference import ReferenceTrajectory
from hystctl.simulation.settled import period_peaks, settle
from tests.test_cli_simulate import write_config, write_pi
from tests.test_study import SIM, _controller

REF = ReferenceTrajectory(ramp_start=0.1, ramp_end=0.5, milling_start=1.0, end_time=41.0)
RATE = 1000.0


def _signal(envelope) -> tuple[np.ndarray, np.ndarray]:
    """e(t) = envelope(period index) x sin(2 pi t) over 40 milling periods, in metres."""
    t = np.arange(int(REF.end_time * RATE) + 1) / RATE
    k = np.floor(t - REF.milling_start).astype(int)
    e = np.array([envelope(int(i)) for i in k]) * np.sin(2 * np.pi * t) * 1e-6
    return t, e


def _settle(t, e, **kw):
    args = dict(tolerance=0.03, window=10, max_periods=40, milling_tolerance_um=2.0,
                unstable=False)
    args.update(kw)
    return settle(t, e, REF, **args)


def test_period_peaks_split_the_milling_phase_into_whole_periods() -> None:
    t, e = _signal(lambda k: 1.0 + k)
    peaks, rms = period_peaks(t, e, REF)
    assert peaks.size == 40  # the sample at exactly 41 s starts a 41st period: not counted
    np.testing.assert_allclose(peaks, 1.0 + np.arange(40), rtol=1e-4)
    np.testing.assert_allclose(rms, peaks / math.sqrt(2), rtol=1e-3)


def test_a_decaying_transient_settles_where_its_tail_enters_the_band() -> None:
    # envelope 1 + 2 exp(-k / 2.7), monotone: the tail from period k lies in the 3 % band
    # when its first peak is within 3 % of the last one; settled at the first such k
    t, e = _signal(lambda k: 1.0 + 2.0 * math.exp(-k / 2.7))
    st = _settle(t, e)
    tail = 1.0 + 2.0 * np.exp(-np.arange(40) / 2.7)
    first = next(k for k in range(1, 40) if (tail[k] - tail[-1]) <= 0.03 * tail[k])
    assert st.settled and st.periods == first + 1
    assert st.max_error_um == pytest.approx(tail[first], rel=1e-4)
    assert st.meets_tolerance


def test_an_intermittent_burst_near_the_cap_is_not_settled() -> None:
    # a quiet tail of 8 periods after a burst: shorter than the 10-period window
    t, e = _signal(lambda k: 5.8 if k == 31 else 4.4)
    st = _settle(t, e)
    assert not st.settled and not st.meets_tolerance and st.periods == 40
    assert st.max_error_um == pytest.approx(5.8, rel=1e-4)  # over the last 10 periods
    assert _settle(t, e, window=8).settled


def test_an_unstable_run_has_no_settled_metric() -> None:
    t, e = _signal(lambda k: 1.0)
    st = _settle(t, e, unstable=True)
    assert not st.settled and math.isnan(st.max_error_um)


def test_members_are_seeded_member_zero_is_the_run_and_phases_cover_a_turn() -> None:
    a = member_setups(16, 0.3, 1e-12, 7, 1e-4, 8e3)
    b = member_setups(16, 0.3, 1e-12, 7, 1e-4, 8e3)
    assert [m.tone_phase for m in a] == [m.tone_phase for m in b]
    assert all(np.array_equal(x.initial_state, y.initial_state) for x, y in zip(a, b, strict=True))
    assert a[0].tone_phase == 0.3 and not np.any(a[0].initial_state)
    steps = np.diff(np.unwrap([m.tone_phase for m in a]))
    np.testing.assert_allclose(steps, 2 * np.pi / 16)
    x = np.array([m.initial_state for m in a[1:]])
    assert np.all(np.abs(x[:, 0]) < 1e-15) and np.all(x[:, 0] != 0)  # round-off level of 1e-4 m
    c = member_setups(16, 0.3, 1e-12, 8, 1e-4, 8e3)
    assert not np.array_equal(a[1].initial_state, c[1].initial_state)


def _ensemble(meets: list[bool], note: str = "") -> Ensemble:
    n = len(meets)
    peaks = np.where(meets, 1.5, 2.5)
    cols = {k: np.zeros(n) for k in ("control_rate", "tone_phase", "initial_y",
                                     "initial_velocity", "rms_error_um", "hold_max_error_um")}
    return Ensemble(**cols, member=np.arange(n), max_error_um=peaks,
                    meets_tolerance=np.array(meets), unstable=np.zeros(n, bool),
                    tolerance_um=2.0, relative_perturbation=1e-12, seed=0, note=note)


@pytest.mark.parametrize("meets, verdict", [([True] * 4, "pass"), ([False] * 4, "fail"),
                                            ([True, False, True, True], "undetermined")])
def test_ensemble_verdict_only_when_every_member_agrees(meets: list[bool], verdict: str) -> None:
    ens = _ensemble(meets)
    assert ens.verdict == verdict
    s = ens.summary()["ensemble_max_error_um"]
    assert s["n"] == 4 and s["min"] == min(ens.max_error_um) and s["max"] == max(ens.max_error_um)
    assert s["median"] == pytest.approx(np.median(ens.max_error_um))
    assert _ensemble(meets, note="the 40000 Hz members were refused").verdict == "undetermined"


def test_ensemble_runs_every_member_at_each_rate_and_member_zero_is_the_run() -> None:
    cfg = dataclasses.replace(SIM, checks=RunChecks(ensemble_members=4))
    k = _controller()
    ens = run_ensemble(cfg, "case-ii", k, (20_000.0, 40_000.0))
    assert ens.n == 8 and list(ens.control_rate) == [2e4] * 4 + [4e4] * 4
    base = run_checked_simulation(dataclasses.replace(cfg, checks=RunChecks(
        halved_step=False, no_tone=False, settled=False)), "case-ii", k)
    assert ens.max_error_um[0] == base.metrics.max_error_um  # deterministic, same run
    assert len(set(np.round(ens.max_error_um, 9))) > 1  # the tone phase moves the peak


def test_round_off_probes_decide_convergence_beside_the_halved_step() -> None:
    # Two step sizes that agree by chance (0.8 %, as case iii H-infinity did under
    # OPENBLAS_CORETYPE=Prescott) are not converged when round-off moves the peak by 50 %.
    assert roundoff_spread(5.0, [5.0, 5.1]) == pytest.approx(0.02)
    assert roundoff_spread(5.0, [5.0, float("nan")]) == math.inf  # an unstable probe
    assert math.isnan(roundoff_spread(5.0, []))
    chance = step_convergence(2e4, 5.46, 5.42, 0.05, roundoff_change=0.5, probes=3)
    assert chance.measured and chance.relative_change < 0.05 and not chance.converged
    steady = step_convergence(2e4, 4.41, 4.42, 0.05, roundoff_change=0.013, probes=3)
    assert steady.converged
    assert step_convergence(2e4, 4.41, 4.42, 0.05).converged  # no probes: the step alone


def test_checks_are_validated_by_name() -> None:
    for bad, key in (({"convergence_probes": -1}, "checks.convergence_probes"),
                     ({"ensemble": "sometimes"}, "checks.ensemble"),
                     ({"ensemble_members": 1}, "checks.ensemble_members"),
                     ({"settle_window": 50}, "checks.settle_window"),
                     ({"ensemble_perturbation": 0.1}, "checks.ensemble_perturbation")):
        with pytest.raises(ConfigError, match=key):
            RunChecks(**bad)


def test_cli_json_and_hdf5_carry_settled_and_ensemble(tmp_path: Path,
                                                      capsys: pytest.CaptureFixture[str]) -> None:
    cfg = write_config(tmp_path, checks={"ensemble": "always", "ensemble_members": 3,
                                         "settle_max_periods": 12, "settle_window": 4})
    write_pi(tmp_path / "synth-h2-ii.h5")
    assert main(["simulate", "case-ii", str(cfg), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    ens = summary["ensemble_max_error_um"]
    assert set(ens) >= {"median", "min", "max", "n"} and ens["n"] == 6
    assert summary["verdict"] == summary["ensemble_verdict"]
    assert math.isfinite(summary["settled_max_error_um"])
    assert math.isfinite(summary["settled_rms_error_um"])
    back = read_closed_loop_result(tmp_path / "sim-case-ii-h2.h5")
    assert back.ensemble.n == 6 and back.ensemble.verdict == summary["ensemble_verdict"]
    assert back.ensemble.stats()["median"] == ens["median"]
    assert back.settled.max_error_um == summary["settled_max_error_um"]
    assert back.settled.period_max_error_um.size == 12
