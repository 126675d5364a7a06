"""hystctl.io.config: unknown keys, types, nested sections, round trip, hash stability."""

from __future__ import annotations

from pathlib import Path

import pytest

from hystctl.errors import ConfigError
from hystctl.experiments.fit import FitConfig
from hystctl.io.config import config_hash, dump_yaml, load_config


def _load(tmp_path: Path, text: str) -> FitConfig:
    path = tmp_path / "c.yaml"
    path.write_text(text)
    return load_config(FitConfig, path)


@pytest.mark.parametrize("text, fragment", [
    ("modle: {}\n", "unknown key 'modle'"),
    ("fit:\n  max_nfevs: 3\n", "unknown key 'fit.max_nfevs'"),
    ("fit:\n  max_nfev: 2.5\n", "must be an integer"),
    ("fit:\n  use_strain: 1\n", "true or false"),
    ("model:\n  remanence: abc\n", "must be a number"),
    ("model: 3\n", "must be a mapping"),
    ("synthetic:\n  amplitudes: 3\n", "must be a list"),
    ("model:\n  reciprocal_slope: 0\n", "reciprocal_slope"),
    ("quadrature:\n  coercive_points: 30\n", "multiple of points_per_panel"),
    ("[1, 2]\n", "top level must be a mapping"),
    ("a: [\n", "malformed YAML"),
])
def test_bad_configs(tmp_path: Path, text: str, fragment: str) -> None:
    with pytest.raises(ConfigError, match=fragment.replace("(", r"\(")):
        _load(tmp_path, text)


def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="not found"):
        load_config(FitConfig, tmp_path / "nope.yaml")


def test_nested_sections_and_yaml_exponent(tmp_path: Path) -> None:
    cfg = _load(tmp_path, "model:\n  coercive_spread: 2e8\nfit:\n  hold_if_weak: []\n")
    assert cfg.model.coercive_spread == 2e8  # YAML 1.1 reads '2e8' as a string
    assert cfg.fit.hold_if_weak == ()


def test_round_trip_and_hash(tmp_path: Path) -> None:
    cfg = _load(tmp_path, "synthetic:\n  seed: 7\ndata: [a.csv]\n")
    path = tmp_path / "dump.yaml"
    path.write_text(dump_yaml(cfg))
    back = load_config(FitConfig, path)
    assert back == cfg
    assert config_hash(back) == config_hash(cfg) == config_hash(load_config(FitConfig, path))
    assert config_hash(FitConfig()) != config_hash(cfg)
    assert len(config_hash(cfg)) == 64
