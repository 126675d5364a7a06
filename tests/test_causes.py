"""Causes as plugins (issue 25, item 2): one module per built-in cause, the catalogue a
registry, no name comparisons outside them; compound effects in every generator.

* Every built-in cause is a ``CAUSE`` record of its own module in
  ``hystctl/diagnosis/causes`` and the catalogue registers exactly those, in table order.
* Outside the causes package and the registry, no diagnosis stage compares cause names.
* A compound effect (``"rate_dependence+sensor_delay"``, ``"sensor_offset"`` with another)
  hides both effects, each at the strength the single effect gets from the same seed,
  in the HEM, Jiles-Atherton and Bouc-Wen generators.
* A single-effect set is bit for bit what it was before the causes moved (digests
  recorded on the code before the change, on this project's machine).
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


def _digest(ds) -> str:
    h = hashlib.sha256()
    for e in ds.experiments:
        for a in (e.field, e.magnetization, e.time, e.strain):
            h.update(np.ascontiguousarray(a, dtype=float).tobytes())
        h.update(json.dumps(e.metadata, sort_keys=True).encode())
    h.update(json.dumps(ds.strength, sort_keys=True).encode())
    return h.hexdigest()


#: Digests of single-effect sets made by the generators before the causes moved.
BEFORE = {
    "hem:rate_dependence:1000": "d81cc859b47f11ca7ba84bdb6235921169926abf18500298e79adeb56f08bf43",
    "hem:sensor_offset:1001": "047ae13ca8e6cd626d9445c603b4fc71119ea025e574f7c744a0a4fde5f0149b",
    "ja:sensor_delay:1000": "d3348448591c2f8746163b614a59dde4533c5fcb78c6ea968de80b2ffbb3e690",
    "ja:lognormal_coercivity:1000":
        "5ba9e9dfe4c399436f6a09788dc4f353d58593c18947dae4831fe69f59e5c94e",
    "bw:rate_dependence:1000": "e7e368756e2d6ab14368435423eb6b1cc3a6a60661d1f54bbf0ce7be1d75893e",
    "bw:sensor_offset:1001": "fc22fe84d25de561388b194df0979540c9402c85b9cb73b1067f54c82b647d1f",
}


@pytest.mark.parametrize("key", sorted(BEFORE))
def test_single_effect_sets_are_unchanged(key) -> None:
    generator, effect, seed = key.split(":")
    ds = sweep.dataset(generator, SyntheticSpec(effect=effect, seed=int(seed),
                                                noise="ar1" if int(seed) % 2 else "white"))
    assert _digest(ds) == BEFORE[key]
