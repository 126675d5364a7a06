"""Work no guard bounded (the audit after issue 9): every config field that sets an amount
of work is refused past its bound, by key, in one line, before any numerics.

Each case of the audit hung for 60-90 s or more, or died with a MemoryError or an
OverflowError (exit code 1); here each is exit code 2 within a couple of seconds with one
``hystctl: error:`` line naming the key.  Runs go through :func:`hystctl.cli.main`
in-process, with every command's orchestration replaced by a stub that fails the test if
it is reached (as in tests/test_hostile_input.py).  The numbers are the audit's, or the
smallest round value past the bound of :mod:`hystctl.io.limits` that the comment names.
"""

from __future__ import annotations

import dataclasses
import importlib
import math
import time
from pathlib import Path

import pytest
import yaml

from hystctl.config_reference import COMMANDS, constants, unit_of
from hystctl.errors import ConfigError
from hystctl.experiments.diagnose import DiagnoseConfig
from hystctl.experiments.fit import FitConfig
from hystctl.experiments.invert import InvertConfig
from hystctl.experiments.simulate import SimulateConfig
from hystctl.experiments.study import StudyConfig
from hystctl.io import limits
from hystctl.io.config import from_mapping, load_config
from tests.test_cli_simulate import write_config
from tests.test_hostile_input import NUMERICS, one_line_exit_2

REPO = Path(__file__).resolve().parents[1]

#: Wall-clock seconds a refusal may take in-process ("within a couple of seconds").
FAST = 2.0


@pytest.fixture
def no_numerics(monkeypatch: pytest.MonkeyPatch) -> None:
    """Every command's orchestration fails the test if it is reached."""
    def _reached(*args, **kwargs):
        pytest.fail("the numerics ran before the bad config was refused")

    for module, names in NUMERICS.items():
        mod = importlib.import_module(module)
        for name in names:
            monkeypatch.setattr(mod, name, _reached)


def refused(capsys: pytest.CaptureFixture[str], argv: list[str], *fragments: str) -> str:
    """``hystctl argv`` is one line, exit 2, fast, naming every fragment; that line."""
    start = time.perf_counter()
    err = one_line_exit_2(capsys, argv)
    assert time.perf_counter() - start < FAST, err
    for fragment in fragments:
        assert fragment in err, (fragment, err)
    return err


def _yaml(tmp_path: Path, mapping: dict, name: str = "bad.yaml") -> Path:
    path = tmp_path / name
    path.write_text(yaml.safe_dump(mapping))
    return path


def _simulate(tmp_path: Path, **overrides: dict) -> list[str]:
    return ["simulate", "case-ii", str(write_config(tmp_path, **overrides)), "--controller",
            "h2", "--out", str(tmp_path / "out" / "sim.h5")]


# --- 1: Algorithm 1's field step ------------------------------------------------------
# 1e-300 never moves the field (below its round-off: the loop spun for ever); 1e-6 is
# 2.2e5 A/m / 1e-6 = 2e11 steps across the default set's switching range.
@pytest.mark.parametrize("step", [1e-300, 1e-6])
def test_1_inverse_field_step(tmp_path: Path, capsys, no_numerics, step: float) -> None:
    err = refused(capsys, _simulate(tmp_path, loop={"inverse_field_step": step}),
                  "loop.inverse_field_step", "MAX_INVERSE_STEPS", "A/m")
    assert "raise it to at least" in err


def test_1_bias_far_beyond_the_model_makes_the_step_round_off(tmp_path: Path, capsys,
                                                                no_numerics) -> None:
    # 50 A/m (the shipped step) added to a field of 1e29 A/m is lost to round-off
    # (its spacing there is ~1.7e13 A/m): the range includes |bias|, 2e29 / 50 = 4e27.
    refused(capsys, _simulate(tmp_path, loop={"bias_field": 1e29}), "loop.inverse_field_step")


def test_1_invert_and_delta_h_steps(tmp_path: Path, capsys, no_numerics) -> None:
    # the same 1e-6 A/m in hystctl invert's inverse.field_step ...
    cfg = _yaml(tmp_path, {"inverse": {"field_step": 1e-6}})
    refused(capsys, ["invert", str(cfg), "--out", str(tmp_path / "inv.h5")],
            "inverse.field_step", str(cfg))
    # ... and as the smallest of the Delta-H study's steps (the shipped list is 2..5000)
    cfg = _yaml(tmp_path, {"delta_h": {"field_steps": [1e-6, 2.0, 50.0]}})
    refused(capsys, ["study", "delta-h", str(cfg), "--out", str(tmp_path / "s.h5")],
            "delta_h.field_steps")


def test_1_field_range_is_the_models_switching_range() -> None:
    # Terfenol-D, truncation 4: Hc_bar + 4 sqrt(b/2) + 4 sqrt(b_bar/2) = 1.086e5 A/m
    rule = limits.STEP_RULES[0]
    span = limits.field_range(SimulateConfig(), rule)
    assert span == pytest.approx(2 * (300 + 4 * math.sqrt(1e8 / 2) + 4 * math.sqrt(8e8 / 2)))
    # the finest shipped step (2 A/m) is about 1000 times inside the bound
    assert span / 2.0 < limits.MAX_INVERSE_STEPS / 500


# --- 2: ensemble size and convergence probes --------------------------------------------
@pytest.mark.parametrize("key,bound", [("ensemble_members", "MAX_ENSEMBLE_MEMBERS"),
                                       ("convergence_probes", "MAX_PROBES")])
def test_2_ensemble_and_probes(tmp_path: Path, capsys, no_numerics, key: str,
                               bound: str) -> None:
    # 1e9: the audit's value (each member or probe is two closed-loop runs)
    refused(capsys, _simulate(tmp_path, checks={key: 10**9, "ensemble": "always"}),
            f"checks.{key}", bound, "1e+09")


def test_2_discrepancy_probes(tmp_path: Path, capsys, no_numerics) -> None:
    # the discrepancy study's own probes (shipped 3); refused before its result is read
    cfg = _yaml(tmp_path, {"discrepancy": {"probes": 10**9}})
    refused(capsys, ["study", "discrepancy", str(tmp_path / "diagnose.h5"), str(cfg),
                     "--out", str(tmp_path / "s.h5")], "discrepancy.probes", "MAX_PROBES")


# --- 3: the settled run's periods -------------------------------------------------------
def test_3_settle_max_periods(tmp_path: Path, capsys, no_numerics) -> None:
    # 1e9 periods at 5 Hz and 20 kHz: 4e12 samples (the audit's MemoryError, 29 TiB)
    refused(capsys, _simulate(tmp_path, checks={"settle_max_periods": 10**9}),
            "checks.settle_max_periods")


def test_3_settle_max_periods_past_its_count(tmp_path: Path, capsys, no_numerics) -> None:
    # 50 000 periods (past MAX_PERIODS, 40 000) of a 50 Hz stroke at 1 kHz fit in memory
    # (1e6 samples); the count bound refuses them
    err = refused(capsys, _simulate(tmp_path, reference={"stroke_frequency": 50.0},
                                    loop={"control_rate": 1000.0},
                                    checks={"settle_max_periods": 50_000}),
                  "checks.settle_max_periods = 50000", "MAX_PERIODS")
    assert "at most 40000" in err


# --- 4: quadratures of every command ----------------------------------------------------
def test_4_diagnose_quadrature(tmp_path: Path, capsys, no_numerics) -> None:
    # 1e6 points per axis: the audit's MemoryError (1e12 relays)
    cfg = _yaml(tmp_path, {"diagnose": {"quadrature_points": 1_000_000}})
    data = tmp_path / "data"
    data.mkdir()
    refused(capsys, ["diagnose", str(data), str(cfg), "--out",
                     str(tmp_path / "out")], "diagnose.quadrature_points", str(cfg))
    refused(capsys, ["diagnose-synth", str(tmp_path / "gen"), str(cfg)],
            "diagnose.quadrature_points")


def _argv(command: str, cfg: Path, tmp_path: Path) -> list[str]:
    out = str(tmp_path / "out" / "r.h5")
    return {"fit": ["fit", str(cfg), "--out", out], "invert": ["invert", str(cfg), "--out", out],
            "simulate": ["simulate", "case-ii", str(cfg), "--out", out]}[command]


@pytest.mark.parametrize("command", ["fit", "invert", "simulate"])
@pytest.mark.parametrize("quadrature,key,bound", [
    # 2**20 x 8 relays is only 512 MiB, under the memory limit: the axis bound refuses it
    ({"coercive_points": 2**20, "interaction_points": 8}, "quadrature.coercive_points",
     "MAX_QUADRATURE_POINTS"),
    ({"coercive_points": 8, "interaction_points": 2**20}, "quadrature.interaction_points",
     "MAX_QUADRATURE_POINTS"),
    # Gauss-Legendre of order 2048 (past 1024): its eigenproblem alone takes about 1 s
    ({"coercive_points": 2048, "interaction_points": 2048, "points_per_panel": 2048},
     "quadrature.points_per_panel", "MAX_POINTS_PER_PANEL"),
])
def test_4_quadrature_of_every_command(tmp_path: Path, capsys, no_numerics, command: str,
                                       quadrature: dict, key: str, bound: str) -> None:
    cfg = (write_config(tmp_path, quadrature=quadrature) if command == "simulate"
           else _yaml(tmp_path, {"quadrature": quadrature}))
    refused(capsys, _argv(command, cfg, tmp_path), key, bound)


# --- 5: HYSTCTL_MAX_MEMORY is parsed strictly ---------------------------------------------
@pytest.mark.parametrize("text", ["1e400", "1" + "0" * 400])
def test_5_memory_env_overflow_is_one_line(tmp_path: Path, capsys, no_numerics,
                                           monkeypatch: pytest.MonkeyPatch, text: str) -> None:
    # the audit's 1e400 and a 401-digit number (the OverflowError, exit code 1)
    monkeypatch.setenv(limits.MEMORY_ENV, text)
    refused(capsys, _simulate(tmp_path), "HYSTCTL_MAX_MEMORY", "8G")


@pytest.mark.parametrize("text", [
    "1e400", "1" + "0" * 400, "inf", "nan", "0", "0K", "-1", "0.1", "1.5e3G", "2**60", "8 X",
    "1048577T",  # 2**60 + 2**40 bytes: past MAX_MEMORY_LIMIT (1048576T = 2**60)
    "99999999999999999999",  # 20 digits, past 2**60
])
def test_5_memory_env_rejects(monkeypatch: pytest.MonkeyPatch, text: str) -> None:
    monkeypatch.setenv(limits.MEMORY_ENV, text)
    with pytest.raises(ConfigError) as info:
        limits.memory_limit()
    message = str(info.value)
    assert "\n" not in message and message.startswith(limits.MEMORY_ENV)
    assert "e.g. 8G" in message and len(message) < 250


@pytest.mark.parametrize("text,value", [
    ("8G", 8 * 2**30), ("1.5K", 1536), ("4096", 4096), (" 2 MiB ", 2 * 2**20),
    ("1gb", 2**30), ("1048576T", 2**60), ("1", 1), ("", limits.DEFAULT_MEMORY_LIMIT),
])
def test_5_memory_env_accepts(monkeypatch: pytest.MonkeyPatch, text: str, value: int) -> None:
    monkeypatch.setenv(limits.MEMORY_ENV, text)
    assert limits.memory_limit() == value


# --- 6: batch sizes (hystctl sweep's --seeds x --vary) ------------------------------------
def test_6_batch_runs_within_the_bound_pass() -> None:
    # 40 000: the shipped robust search (100 candidates x 200 draws x 2 controllers)
    for n in (1, 40_000, limits.MAX_BATCH_RUNS):
        limits.check_batch_runs(n, "sweep simulate")


@pytest.mark.parametrize("n", [limits.MAX_BATCH_RUNS + 1, 1e18, math.inf, math.nan])
def test_6_batch_runs_past_the_bound(n: float) -> None:
    with pytest.raises(ConfigError) as info:
        limits.check_batch_runs(n, "sweep simulate configs/simulate.yaml")
    message = str(info.value)
    assert "\n" not in message
    assert message.startswith("sweep simulate configs/simulate.yaml: --seeds x --vary gives")
    assert "runs" in message and "fewer seeds" in message


def test_6_batch_runs_names_the_key_and_the_memory(monkeypatch: pytest.MonkeyPatch) -> None:
    with pytest.raises(ConfigError, match=r"^s: --seeds 2000000 gives 2e\+06 runs"):
        limits.check_batch_runs(2_000_000, "s", key="--seeds 2000000")
    # 1000 queued runs of 4 KiB are 4 MiB, over a 1 MiB limit
    monkeypatch.setenv(limits.MEMORY_ENV, "1M")
    with pytest.raises(ConfigError, match="HYSTCTL_MAX_MEMORY") as info:
        limits.check_batch_runs(1000, "s")
    assert "queued configs" in str(info.value)
    limits.check_batch_runs(100, "s")


def test_6_check_count_is_one_line_with_the_fix() -> None:
    limits.check_count(3, 3, "--jobs", "workers", "diagnose-sweep", "lower --jobs")
    for value in (4, math.inf, math.nan, "many"):
        with pytest.raises(ConfigError) as info:
            limits.check_count(value, 3, "--jobs", "workers", "diagnose-sweep",  # type: ignore
                               "lower --jobs")
        message = str(info.value)
        assert message.startswith("diagnose-sweep: --jobs gives ") and "\n" not in message
        assert message.endswith("over the bound of 3; lower --jobs")


# --- 7: every other count of every config -----------------------------------------------
@pytest.mark.parametrize("cls,mapping,key,bound", [
    (FitConfig, {"fit": {"max_nfev": 10**9}}, "fit.max_nfev", "MAX_FUNCTION_EVALUATIONS"),
    # 50 000 periods (past 40 000) of 20 samples: 2e6 samples, well inside the memory limit
    (FitConfig, {"synthetic": {"periods": 5e4, "samples_per_period": 20}},
     "synthetic.periods", "MAX_PERIODS"),
    (FitConfig, {"synthetic": {"samples_per_period": 1000, "amplitudes": [1e4] * 1000,
                               "periods": 40}},  # 4e7 samples, ~4.8 GiB
     "synthetic.samples_per_period x synthetic.periods x synthetic.amplitudes", "memory"),
    (DiagnoseConfig, {"diagnose": {"max_nfev": 10**9}}, "diagnose.max_nfev",
     "MAX_FUNCTION_EVALUATIONS"),
    (DiagnoseConfig, {"diagnose": {"restarts": 10**9}}, "diagnose.restarts", "MAX_RESTARTS"),
    (DiagnoseConfig, {"synthetic": {"samples_per_cycle": 10**7}},
     "synthetic.samples_per_cycle", "MAX_SAMPLES_PER_CYCLE"),
    # 200 000: twice the 100 000 that analysis.points itself allows
    (StudyConfig, {"speed": {"analysis_points": 200_000}}, "speed.analysis_points",
     "MAX_FREQUENCY_POINTS"),
    (StudyConfig, {"delta_h": {"timing_repeats": 10**9}}, "delta_h.timing_repeats",
     "MAX_REPEATS"),
    (StudyConfig, {"mismatch": {"draws": 10**9}}, "mismatch.draws", "MAX_BATCH_RUNS"),
    (StudyConfig, {"robust": {"candidates": 10_000, "draws": 10_000}},
     "robust.candidates x robust.draws", "MAX_BATCH_RUNS"),
    (StudyConfig, {"speed": {"end_time": 1e7}}, "speed.end_time", "MAX_HORIZON"),
    (StudyConfig, {"mismatch": {"end_time": 1e7}}, "mismatch.end_time", "MAX_HORIZON"),
    (StudyConfig, {"bias": {"bias_fields": [0.0] * 1001}}, "bias.bias_fields",
     "MAX_LIST_ITEMS"),
    (InvertConfig, {"signal": {"duration": 1e5, "sample_rate": 3.0}}, "signal.duration",
     "MAX_HORIZON"),
    (SimulateConfig, {"loop": {"control_rate": 10.0}, "reference": {"end_time": 1e5}},
     "reference.end_time", "MAX_HORIZON"),
])
def test_7_every_count_is_bounded(cls: type, mapping: dict, key: str, bound: str) -> None:
    # each value is 1000 times its bound or more, or the smallest round value past it
    config = from_mapping(cls, mapping, source="c.yaml")
    with pytest.raises(ConfigError) as info:
        limits.check_resources(config, "c.yaml")
    message = str(info.value)
    assert message.startswith(f"c.yaml: {key}") and "\n" not in message, message
    assert bound in message if bound != "memory" else "of memory" in message, message


def test_7_the_cli_refuses_a_count_too(tmp_path: Path, capsys, no_numerics) -> None:
    # the same guard through hystctl fit and hystctl study (1e9: the audit's size)
    cfg = _yaml(tmp_path, {"fit": {"max_nfev": 10**9}})
    refused(capsys, ["fit", str(cfg), "--out", str(tmp_path / "f.h5")], "fit.max_nfev")
    cfg = _yaml(tmp_path, {"mismatch": {"draws": 10**9}})
    refused(capsys, ["study", "mismatch", str(cfg), "--out", str(tmp_path / "s.h5")],
            "mismatch.draws", "MAX_BATCH_RUNS")


# --- 8: no shipped config and no default is near a bound ----------------------------------
_CLASS_OF = {shipped: cls for _, cls, shipped in COMMANDS}
SHIPPED = sorted((REPO / "configs").glob("*.yaml"))


def _ratio(estimate: limits.Estimate) -> float:
    rule = estimate.rule
    if rule.bound == limits.MEMORY:
        return estimate.count * rule.each / limits.DEFAULT_MEMORY_LIMIT
    return estimate.count / limits.bound_value(rule.bound)


@pytest.mark.parametrize("path", [*SHIPPED, None],
                         ids=[p.name for p in SHIPPED] + ["defaults"])
def test_8_shipped_configs_are_far_inside_every_bound(path: Path | None,
                                                     monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv(limits.MEMORY_ENV, raising=False)
    configs = ([load_config(_CLASS_OF[f"configs/{path.stem.split('-')[0]}.yaml"], path)]
               if path is not None else [cls() for _, cls, _ in COMMANDS])
    for config in configs:
        limits.check_resources(config, "shipped")
        for e in limits.estimates(config):
            assert _ratio(e) < 0.05, (e.keys, e.count, e.rule.bound)  # 20 times inside
        for rule in limits.STEP_RULES:
            value = limits._get(config, rule.step)
            if value is not None:
                step = min(value) if isinstance(value, tuple) else value
                assert limits.field_range(config, rule) / step < limits.MAX_INVERSE_STEPS / 20


def test_8_every_bound_is_documented_with_a_unit() -> None:
    documented = {name: doc for name, _, doc in constants()}
    names = {r.bound for r in limits.RULES if r.bound != limits.MEMORY}
    names |= {"MAX_INVERSE_STEPS", "MAX_LIST_ITEMS", "MAX_BATCH_RUNS", "MAX_MEMORY_LIMIT"}
    for name in sorted(names):
        assert name in documented, name
        assert unit_of(documented[name]), name
    page = (REPO / "docs" / "config.md").read_text()
    for name in names:
        assert f"`{name}`" in page, name


def test_8_a_bound_is_a_frozen_table_not_a_special_case() -> None:
    # the tables are the guard: each rule names a real bound and real keys
    fields = set()
    for _, cls, _ in COMMANDS:
        stack = [(cls(), "")]
        while stack:
            node, prefix = stack.pop()
            for f in dataclasses.fields(node):
                value = getattr(node, f.name)
                fields.add(f.name)
                if dataclasses.is_dataclass(value):
                    stack.append((value, f"{prefix}{f.name}."))
    for rule in limits.RULES:
        assert rule.bound == limits.MEMORY or rule.bound in vars(limits), rule
        for key in rule.keys + rule.needs:
            assert key.removeprefix("1/").split(".")[-1] in fields, (rule, key)
