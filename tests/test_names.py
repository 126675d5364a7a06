"""The names every layer shares are defined once (hystctl.names) and checked once."""

from __future__ import annotations

import pytest

from hystctl import names
from hystctl.errors import ConfigError, SimulationError, SynthesisError


def test_every_layer_reads_the_same_objects() -> None:
    from hystctl.control import controller
    from hystctl.diagnosis import sweep
    from hystctl.experiments import simulate, verdicts
    from hystctl.simulation import closed_loop

    assert controller.KINDS is names.KINDS is verdicts.KINDS
    assert controller.STRUCTURES is names.STRUCTURES
    assert closed_loop.CASES is names.CASES
    assert simulate.DESIGN_FOR_CASE is names.DESIGN_FOR_CASE
    assert sweep.GENERATORS is names.GENERATORS and sweep.BOTH is names.BOTH_GENERATORS


@pytest.mark.parametrize(("check", "bad", "error"), [
    (names.check_kind, "lqg", SynthesisError), (names.check_case, "case-iv", SimulationError),
    (names.check_generator, "preisach", ConfigError)])
def test_one_check_each_naming_the_valid_values(check, bad, error) -> None:
    with pytest.raises(error, match=repr(bad)):
        check(bad)
    with pytest.raises(ConfigError):
        check(bad, ConfigError)


def test_the_controller_kind_is_checked_by_the_one_rule() -> None:
    from hystctl.experiments.simulate import check_kind

    with pytest.raises(SimulationError, match="use --controller h2 or hinf"):
        check_kind("lqg")
    assert [check_kind(k) for k in names.KINDS] == list(names.KINDS)


def test_the_analysis_samples_at_the_loop_rate() -> None:
    from hystctl.experiments.synth import AnalysisSettings
    from hystctl.simulation.closed_loop import CONTROL_RATE, LoopSettings

    assert AnalysisSettings().sample_rate == LoopSettings().control_rate == CONTROL_RATE
