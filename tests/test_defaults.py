"""Every command runs without a config where its help says the config is optional.

Two layers.  The fast tests check the built-in defaults themselves: each config class
(the ``COMMANDS`` of :mod:`hystctl.config_reference`, the classes ``--help`` names)
builds with no arguments, every config file a default names exists, a default that
names another section's entry finds it there, and each default equals the shipped
``configs/*.yaml`` but for the few keys listed in :data:`SHIPPED_DIFFERS` -- so every
study a ``make`` target runs from a shipped config (the weight search, the 50 Hz
study, ...) also runs the built-in defaults.  The slow test runs every command with
no config argument, as a user would after reading its ``--help``.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path
from typing import Any

import pytest

from hystctl.cli import main
from hystctl.config_reference import COMMANDS
from hystctl.io.config import load_config, to_mapping

REPO = Path(__file__).resolve().parents[1]

#: Where a shipped config chooses otherwise than its class, on purpose (key: why).
SHIPPED_DIFFERS = {
    "hystctl invert": {
        # Figure 7 at the paper's 64 x 64 quadrature; the default is the 32 x 32 of
        # every other command (configs/invert.yaml's comment).
        "quadrature.coercive_points", "quadrature.interaction_points"},
    "hystctl diagnose, hystctl diagnose-synth": {
        # configs/diagnose.yaml hides an effect (sensor_delay, seed 7, AR(1) noise) so
        # that make diagnose has one to find; the default set hides none.
        "synthetic.effect", "synthetic.seed", "synthetic.noise"},
}


def _same(a: Any, b: Any) -> bool:
    """Equal, numbers written as text in YAML ('9.0e7') read as numbers."""
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, (int, float, str)) and isinstance(b, (int, float, str)) \
            and not isinstance(a, bool) and not isinstance(b, bool):
        try:
            x, y = float(a), float(b)
        except ValueError:
            return a == b
        return x == y or (math.isnan(x) and math.isnan(y))
    return a == b


def _sections(obj: Any, path: str = "") -> list[tuple[str, Any]]:
    """(dotted path, value) of every leaf field of a dataclass tree."""
    out = []
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        if dataclasses.is_dataclass(value):
            out += _sections(value, f"{path}{f.name}.")
        else:
            out.append((f"{path}{f.name}", value))
    return out


@pytest.mark.parametrize(("command", "cls", "shipped"), COMMANDS,
                         ids=[c for c, _, _ in COMMANDS])
def test_the_defaults_build_and_name_files_that_exist(command: str, cls: type,
                                                      shipped: str) -> None:
    default = cls()  # every __post_init__ check passes on the defaults
    for key, value in _sections(default):
        if isinstance(value, str) and value.endswith((".yaml", ".yml")):
            assert (REPO / value).is_file(), f"{command}: default {key} = {value} is missing"


@pytest.mark.parametrize(("command", "cls", "shipped"), COMMANDS,
                         ids=[c for c, _, _ in COMMANDS])
def test_the_defaults_are_the_shipped_configs(command: str, cls: type, shipped: str) -> None:
    """Each key of the built-in default equals configs/<command>.yaml's (the configs the
    make targets run), but for the keys SHIPPED_DIFFERS names with its reason."""
    default = {k: to_mapping(v) for k, v in _sections(cls())}
    ours = {k: to_mapping(v) for k, v in _sections(load_config(cls, REPO / shipped))}
    assert default.keys() == ours.keys()
    differ = {k for k in default if not _same(default[k], ours[k])}
    assert differ == SHIPPED_DIFFERS.get(command, set()), {
        k: (default[k], ours[k]) for k in differ}


def test_the_study_default_variant_is_a_default_speed_variant() -> None:
    """`hystctl study discrepancy RESULT` runs discrepancy.variant's 50 Hz design out of
    speed.variants: the defaults name one that the defaults hold (the failure a user met:
    'recentred-we-x50' is not a speed.variants name)."""
    from hystctl.experiments.study import StudyConfig

    cfg = StudyConfig()
    assert cfg.discrepancy.variant in cfg.speed.variants
    # and it is the shipped 50 Hz design: W_e's gain x50 of configs/synth-50hz.yaml's
    assert cfg.speed.variants[cfg.discrepancy.variant] == {"weights.error.gain": 9.0e7}


def _json(capsys: pytest.CaptureFixture[str], argv: list[str]) -> dict:
    assert main([*argv, "--json"]) == 0, capsys.readouterr().err[-2000:]
    return json.loads(capsys.readouterr().out)


@pytest.mark.slow
def test_every_command_runs_without_its_config(tmp_path: Path,
                                               capsys: pytest.CaptureFixture[str],
                                               monkeypatch: pytest.MonkeyPatch) -> None:
    """Each command whose help says 'built-in defaults if omitted', run with no config
    (in the repository root, where the defaults' configs/ paths point; every output
    in tmp_path).  212 s on 2 shared cores at load average 8-9 (2026-12-24)."""
    monkeypatch.chdir(REPO)
    t = tmp_path
    _json(capsys, ["invert", "--out", str(t / "invert.h5")])
    _json(capsys, ["fit", "--out", str(t / "fit.h5")])
    for kind in ("h2", "hinf"):
        for case in ("case-ii", "case-iii"):
            _json(capsys, ["synth", f"--{kind}", "--case", case,
                           "--out", str(t / f"synth-{kind}-{case[5:]}.h5")])
    sim = _json(capsys, ["simulate", "case-ii", "--controllers", str(t),
                         "--out", str(t / "sim.h5")])
    assert sim["verdict"] in ("pass", "fail")
    _json(capsys, ["diagnose-synth", str(t / "none")])
    _json(capsys, ["diagnose", str(t / "none"), "--out", str(t / "diagnose-none")])
    # a rate-dependent set (the one config here: diagnose-synth's effect), so that the
    # discrepancy study without a config also runs its 50 Hz designs, the path that failed
    spec = t / "rate.yaml"
    spec.write_text("synthetic:\n  effect: rate_dependence\n  seed: 7\n")
    _json(capsys, ["diagnose-synth", str(t / "rate"), str(spec)])
    found = _json(capsys, ["diagnose", str(t / "rate"), "--out", str(t / "diagnose-rate")])
    assert found["cause"] == "rate_dependence", found["cause"]
    study = _json(capsys, ["study", "discrepancy", str(t / "diagnose-rate" / "diagnose.h5"),
                           "--controllers", str(t), "--out", str(t / "discrepancy.h5")])
    assert {g["stroke_frequency_hz"] for g in study["groups"]} == {1.0, 50.0}
    for name in ("delta-h", "scale-factor"):
        _json(capsys, ["study", name, "--controllers", str(t),
                       "--out", str(t / f"study-{name}.h5")])
    _json(capsys, ["study", "round-trip", str(t / "fit.h5"), "--controllers", str(t),
                   "--out", str(t / "round-trip.h5")])
    _json(capsys, ["sweep", "synth", "--vary", "analysis.points=200", "--out",
                   str(t / "sweep")])
    _json(capsys, ["diagnose-sweep", "--generator", "hem", "--effect", "sensor_offset",
                   "--seeds", "1", "--null-seeds", "1", "--jobs", "1",
                   "--out", str(t / "diagnose-sweep.h5")])
