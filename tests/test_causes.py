"""Causes as plugins (issue 25, item 2): one module per built-in cause, the catalogue a
registry, no name comparisons outside them; compound effects in every generator.

* Every built-in cause is a ``CAUSE`` record of its own module in
  ``hystctl/diagnosis/causes`` and the catalogue registers exactly those, in table order.
* Outside the causes package and the registry, no diagnosis stage compares cause names.
* A compound effect (``"rate_dependence+sensor_delay"``, ``"sensor_offset"`` with another)
  hides both effects, each at the strength the single effect gets from the same seed,
  in the HEM, Jiles-Atherton and Bouc-Wen generators.
* A single-effect set is what it was before the causes moved: its per-channel moments
  (:func:`_fingerprint`) to 1e-9 of the channel's RMS.  Until 2026-12-25 the check was
  a SHA-256 of the arrays' bytes, recorded on an earlier machine; on an AVX2 one (AMD
  EPYC, the same code and libraries) the HEM sets differ in the last bits (presumably the
  math library's CPU-specific paths), so a byte digest tests the machine, not the code.
"""

from __future__ import annotations

import hashlib
import json
import re
from pathlib import Path

import numpy as np
import pytest

from hystctl.diagnosis import catalogue, causes, sweep
from hystctl.diagnosis.synthetic import SyntheticSpec
from hystctl.errors import ConfigError

PKG = Path(__file__).resolve().parents[1] / "hystctl" / "diagnosis"
NAMES = "|".join(catalogue.CANDIDATES)
COMPARISON = re.compile(rf'"({NAMES})"|== *(RATE|DELAY|OFFSET|THERMAL|LOGNORMAL|QUARTIC|'
                        r'DENSITY_SHAPE)\b')
#: Modules that may still name causes: the generators (their per-cause hooks), the sweep
#: (its scoring, sweep_scoring.py, moved out of sweep.py) and judging.
NAMING = {"synthetic.py", "sweep.py", "sweep_scoring.py", "judging.py", "jiles_atherton.py",
          "bouc_wen.py", "multifrequency.py"}


def test_every_built_in_cause_is_one_registered_module() -> None:
    modules = sorted(p.stem for p in (PKG / "causes").glob("*.py")
                     if p.stem not in ("__init__", "base"))
    assert modules == sorted(catalogue.CANDIDATES)
    assert tuple(c.name for c in causes.BUILT_IN_CAUSES) == catalogue.CANDIDATES
    for c in causes.BUILT_IN_CAUSES:
        assert catalogue.CATALOGUE[c.name] is c


def test_no_stage_compares_cause_names() -> None:
    hits = []
    for path in PKG.rglob("*.py"):
        if "causes" in path.parts or path.name == "catalogue.py" or path.name in NAMING:
            continue
        hits += [f"{path.name}:{k}" for k, line in enumerate(path.read_text().splitlines(), 1)
                 if COMPARISON.search(line)]
    assert hits == []


def test_capabilities_give_the_tables_they_replaced() -> None:
    from hystctl.diagnosis import engine

    assert engine.ON_NONPARAMETRIC == ("rate_dependence", "quartic_magnetostriction",
                                       "sensor_delay", "sensor_offset")
    assert engine.JOINT_DENSITY == ("rate_dependence", "thermal_relaxation", "sensor_delay",
                                    "sensor_offset")
    assert engine.PAIRS == (("rate_dependence", "sensor_delay"),)
    assert engine.HOLD_DRIFT == "thermal_relaxation"
    assert catalogue.STATIC_CAUSES == ("lognormal_coercivity", "density_shape")
    assert catalogue.DYNAMIC_CAUSES == ("rate_dependence", "thermal_relaxation")
    assert not catalogue.combinable("thermal_relaxation", "density_shape")
    assert catalogue.strain_only("quartic_magnetostriction")


def test_a_compound_effect_must_be_named_as_combine_names_it() -> None:
    assert catalogue.is_compound("rate_dependence+sensor_delay")
    assert not catalogue.is_compound("sensor_delay+rate_dependence")
    assert not catalogue.is_compound("rate_dependence+thermal_relaxation")
    with pytest.raises(ConfigError):
        SyntheticSpec(effect="sensor_delay+rate_dependence")


def _truth(generator: str, effect: str, seed: int = 1000) -> dict:
    return sweep.dataset(generator, SyntheticSpec(effect=effect, seed=seed,
                                                  samples_per_cycle=200)).strength


#: Entries of a set's truth that describe its size, not a cause's value.
SIZES = {"effect_rms_over_noise", "target_over_noise", "creep_rms_over_noise"}


@pytest.mark.parametrize("generator", ["hem", "ja", "bw"])
@pytest.mark.parametrize("effect", ["rate_dependence+sensor_delay",
                                    "lognormal_coercivity+sensor_offset"])
def test_compound_truth_holds_both_causes_at_their_single_strengths(generator, effect):
    both = _truth(generator, effect)
    for part in catalogue.parts(effect):
        single = _truth(generator, part)
        values = {k: v for k, v in single.items() if k not in SIZES}
        assert values, part
        assert {k: both[k] for k in values} == values


@pytest.mark.parametrize("generator", ["hem", "ja", "bw"])
def test_compound_set_differs_from_each_single(generator) -> None:
    def m(effect):
        ds = sweep.dataset(generator, SyntheticSpec(effect=effect, seed=1001,
                                                    samples_per_cycle=200))
        return np.concatenate([e.magnetization for e in ds.experiments])

    both = m("rate_dependence+sensor_delay")
    assert np.all(np.isfinite(both))
    for part in ("rate_dependence", "sensor_delay"):
        assert not np.allclose(both, m(part))


CHANNELS = ("field", "magnetization", "time", "strain")


def _fingerprint(ds) -> list[float]:
    """Per channel over the set's files in order: the RMS [its unit], the mean and the
    ramp-weighted mean over the RMS [-] (the last sees the samples' order), the sample
    count; then the hidden strengths.  A change of the generated data above round-off
    moves these far beyond 1e-9; a last-bit difference of a machine's math library does
    not."""
    out: list[float] = []
    for name in CHANNELS:
        parts = [getattr(e, name) for e in ds.experiments if getattr(e, name) is not None]
        a = np.concatenate([np.asarray(p, dtype=float) for p in parts]) if parts else np.zeros(1)
        rms = float(np.sqrt(np.mean(a * a))) or 1.0
        ramp = np.linspace(0.0, 1.0, a.size)
        out += [rms, float(np.mean(a)) / rms, float(np.mean(a * ramp)) / rms, float(a.size)]
    return out + [float(ds.strength[k]) for k in sorted(ds.strength)]


def _metadata(ds) -> str:
    """The files' names and metadata, floats to 9 significant digits."""
    def rounded(v):
        if isinstance(v, float):
            return float(f"{v:.9g}")
        if isinstance(v, dict):
            return {k: rounded(x) for k, x in v.items()}
        if isinstance(v, list | tuple):
            return [rounded(x) for x in v]
        return v
    meta = [[e.name, rounded(e.metadata)] for e in ds.experiments]
    return hashlib.sha256(json.dumps(meta, sort_keys=True).encode()).hexdigest()


#: Fingerprints of single-effect sets made by the generators before the causes moved, in
#: tests/data/generator_fingerprints.json
#: (each set's byte digest then was that of the old test, and the sets are unchanged
#: since: the JA and BW ones still match it byte for byte on the AVX2 machine these
#: moments were computed on).
BEFORE = {key: (row["moments"], row["metadata_sha256"]) for key, row in
          json.loads((Path(__file__).parent / "data" / "generator_fingerprints.json")
                     .read_text()).items()}


@pytest.mark.parametrize("key", sorted(BEFORE))
def test_single_effect_sets_are_unchanged(key) -> None:
    generator, effect, seed = key.split(":")
    ds = sweep.dataset(generator, SyntheticSpec(effect=effect, seed=int(seed),
                                                noise="ar1" if int(seed) % 2 else "white"))
    want, meta = BEFORE[key]
    got = _fingerprint(ds)
    assert len(got) == len(want) and _metadata(ds) == meta
    # 1e-9: round-off of the moments over ~1e5 samples is ~1e-13; a data change is >> 1e-6
    np.testing.assert_allclose(got, want, rtol=1e-9, atol=0.0)
