"""Static-base validation: parametric HEM vs nonparametric density on held-out loops."""

from __future__ import annotations

import numpy as np
import pytest

from hystctl.diagnosis.density import DensitySettings
from hystctl.diagnosis.static import (
    NONPARAMETRIC,
    PARAMETRIC,
    quasi_static_loops,
    static_validation,
)
from hystctl.errors import DiagnosisError
from hystctl.measurements import Experiment
from hystctl.models.hem import HomogenizedEnergyModel
from hystctl.models.parameters import TERFENOL_D, QuadratureSettings

#: Small grids for the cheap structural tests (the measured-data tests use the defaults).
SMALL_QUAD = QuadratureSettings(16, 16, 8, 4.0)
SMALL_DENSITY = DensitySettings(coercive_points=6, interaction_points=9,
                                penalties=(0.1, 1.0, 10.0), refine=False)


def _hem_loops(amplitudes, n: int = 160, **meta) -> list[Experiment]:
    """Closed sine loops of a 16 x 16 Terfenol-D HEM, one cycle each, from +amplitude."""
    model = HomogenizedEnergyModel(TERFENOL_D, SMALL_QUAD)
    out = []
    for k, a in enumerate(amplitudes):
        h = a * np.cos(2 * np.pi * np.arange(n + 1) / n)
        out.append(Experiment(f"loop_{k}", h, model.magnetization(np.concatenate([h, h]))[n + 1:],
                              metadata=dict(meta)))
    return out


def _timed(e: Experiment, frequency: float) -> Experiment:
    t = np.arange(len(e)) / (len(e) * frequency)
    return e.with_(name=f"{e.name}_{frequency:g}Hz", time=t,
                   metadata={"frequency_Hz": str(frequency)})


# -- selection, edge cases ------------------------------------------------------------------

def test_quasi_static_selection_keeps_the_slowest_periodic_loops():
    loops = _hem_loops([3e4, 6e4, 1e5], n=80)
    dwell = loops[0].with_(name="dwell", field=np.r_[loops[0].field, np.full(30, 5e3)],
                           magnetization=np.r_[loops[0].magnetization, np.zeros(30)])
    timed = [_timed(e, f) for e in loops for f in (4.0, 1.0)] + [_timed(dwell, 1.0)]
    keep, excluded, selection = quasi_static_loops(timed[::-1])
    assert [e.name for e in keep] == ["loop_0_1Hz", "loop_1_1Hz", "loop_2_1Hz"]
    why = dict(excluded)
    assert "holds the field" in why["dwell_1Hz"]
    assert "4 Hz, above the lowest frequency 1 Hz" in why["loop_1_4Hz"]
    assert selection == "periodic loops at the lowest drive frequency, 1 Hz"
    # untimed loops are quasi-static by the data format: they win over any timed ones
    keep, excluded, selection = quasi_static_loops([*timed, *loops])
    assert [e.name for e in keep] == ["loop_0", "loop_1", "loop_2"] and selection == "untimed loops"
    assert len(excluded) == len(timed)


def test_too_few_loops_is_a_clear_error():
    with pytest.raises(DiagnosisError, match="at least 3 quasi-static loops.*2 loop"):
        static_validation(_hem_loops([3e4, 1e5]), SMALL_QUAD, SMALL_DENSITY)
    # three files, but two share an amplitude: still only two amplitudes
    with pytest.raises(DiagnosisError, match="3 loop\\(s\\), 2 amplitude"):
        static_validation(_hem_loops([3e4, 1e5, 1e5]), SMALL_QUAD, SMALL_DENSITY)
    # a 4 Hz loop does not count beside 1 Hz ones
    loops = [_timed(e, 1.0) for e in _hem_loops([3e4, 1e5])] + [_timed(_hem_loops([6e4])[0], 4.0)]
    with pytest.raises(DiagnosisError, match="lowest drive frequency, 1 Hz: 2 loop"):
        static_validation(loops, SMALL_QUAD, SMALL_DENSITY)


def test_result_is_independent_of_file_order_and_flags_extrapolations():
    loops = _hem_loops([2.5e4, 5e4, 1e5])
    a = static_validation(loops, SMALL_QUAD, SMALL_DENSITY)
    b = static_validation(loops[::-1], SMALL_QUAD, SMALL_DENSITY)
    sa, sb = a.summary(), b.summary()
    sa.pop("seconds"), sb.pop("seconds")
    assert sa == sb
    assert [r.name for r in a.loops] == ["loop_0", "loop_1", "loop_2"]
    assert [r.inside for r in a.loops] == [False, True, False]
    assert [r.name for r in a.inside] == ["loop_1"]
    # the loops come from the parametric family and the nonparametric grid here is
    # deliberately coarse (6 x 9): measured inside held-out 1.87 % against 4.21 %
    assert a.loops[1].parametric_heldout < a.loops[1].nonparametric_heldout
    assert a.better_base == PARAMETRIC


# -- measured loops (../shared) -------------------------------------------------------------

@pytest.fixture(scope="module")
def measured_validation():
    from hystctl.io.data import read_dataset
    from tests.conftest import MEASURED

    if not MEASURED.is_dir():
        pytest.skip(f"measured data not found at {MEASURED}")
    cache = {}

    def run(name):
        if name not in cache:
            cache[name] = static_validation(read_dataset(MEASURED / name))
        return cache[name]
    return run


@pytest.mark.parametrize("name, inside", [
    # measured 2026-12-17 (CHANGELOG.md, real-data building blocks): nonparametric held-out
    # 2.52 / 1.31 % (ferrite loops 2, 3) and 1.90 % (steel loop 2); parametric 5.27 / 2.93 %
    # and 7.12 %.  3 % is issue 10's target itself; the nonparametric error is at
    # least 2.0x below the parametric on every inside loop, so 1.5x leaves room for
    # round-off and BLAS differences while still failing if the two came close.
    ("mnzn-ferrite", [False, True, True, False]),
    # the steel in make test-slow (40 s: the budget of make test); the ferrite stays fast
    pytest.param("m130-27s-steel", [False, True, False], marks=pytest.mark.slow),
])
def test_measured_inside_loops_are_predicted_within_3_percent(measured_validation, name, inside):
    r = measured_validation(name)
    assert r.selection == "untimed loops" and not r.excluded
    assert [x.inside for x in r.loops] == inside
    for x in r.inside:
        assert x.nonparametric_heldout < 3.0, f"{name} {x.name}: {x.nonparametric_heldout:.2f} %"
        assert x.parametric_heldout > 1.5 * x.nonparametric_heldout, x
    assert r.better_base == NONPARAMETRIC
    assert r.max_inside(NONPARAMETRIC) < 3.0 < r.max_inside(PARAMETRIC)


@pytest.mark.parametrize("name", ["mnzn-ferrite",
                                  pytest.param("m130-27s-steel", marks=pytest.mark.slow)])
def test_measured_training_fit_of_the_nonparametric_base(measured_validation, name):
    # measured: nonparametric 1.33 / 1.08 / 0.71 / 0.75 % (ferrite), 1.03 / 1.14 / 0.90 %
    # (steel); parametric 8.15 / 3.29 / 1.81 / 1.95 % and 2.58 / 2.87 / 3.04 %.  2 % is
    # half again the largest nonparametric fit error; each loop must be fitted better
    # than by the parametric base (by 1.7x or more as measured).
    r = measured_validation(name)
    for x in r.loops:
        assert x.nonparametric_fit < 2.0
        assert x.nonparametric_fit < x.parametric_fit
    assert set(r.density.fit_error) == {x.name for x in r.loops}


# -- data our model did not make ------------------------------------------------------------

def _ja(seed: int, coercive: float, saturation: float):
    from hystctl.diagnosis.generators.jiles_atherton import JASpec, generate

    spec = JASpec(seed=seed, coercive_range=(coercive, coercive),
                  saturation_range=(saturation, saturation))
    return static_validation(generate(spec).experiments)


@pytest.mark.slow  # fast JA coverage: tests/test_diagnosis_stages.py (density_shape on JA)
def test_jiles_atherton_soft_material_inside_loop_is_predicted():
    # A Jiles-Atherton set (no relays, no HEM) at a soft-magnetic scale, pinning
    # k = 10 A/m and M_s = 3e4 A/m (the Terfenol-D sets: kA/m and 8e5 A/m).  Measured:
    # the moderate 1 Hz minor loop held out, nonparametric 0.82 %, parametric 1.19 %;
    # the nonparametric training fit 0.37-0.96 %.  Held to the 3 % and to 2 %.
    r = _ja(3, 10.0, 3e4)
    assert r.selection == "periodic loops at the lowest drive frequency, 1 Hz"
    assert sorted(n for n, _ in r.excluded) == ["dwell_a", "dwell_b", "major_16Hz", "major_4Hz"]
    assert [x.name for x in r.inside] == ["minor_moderate_1Hz"]
    assert r.max_inside(NONPARAMETRIC) < 3.0
    assert max(x.nonparametric_fit for x in r.loops) < 2.0


@pytest.mark.slow
def test_nonparametric_validation_is_scale_free():
    # The same JA material three decades harder and two decades stronger (k = 1e4 A/m,
    # M_s = 3e6 A/m): the data are the soft set scaled, and the nonparametric grid and
    # penalty are scaled from the data, so its errors agree to round-off (measured:
    # 2e-14 percentage points); the parametric least squares follows a different path
    # on the relay staircase (measured up to 0.31 points) and is only checked loosely.
    soft, hard = _ja(3, 10.0, 3e4), _ja(3, 1e4, 3e6)
    for a, b in zip(soft.loops, hard.loops, strict=True):
        assert a.nonparametric_heldout == pytest.approx(b.nonparametric_heldout, rel=1e-6)
        assert a.nonparametric_fit == pytest.approx(b.nonparametric_fit, rel=1e-6)
        assert a.parametric_heldout == pytest.approx(b.parametric_heldout, abs=1.0)
    assert soft.better_base == hard.better_base == NONPARAMETRIC


@pytest.mark.slow
def test_hem_data_prefer_the_parametric_base():
    # On data made by the parametric family itself (the diagnosis generator, seed 1)
    # the parametric base must win: measured inside held-out 0.35 % against 0.76 %.
    from hystctl.diagnosis.synthetic import SyntheticSpec, generate

    r = static_validation(generate(SyntheticSpec(seed=1)).experiments)
    assert r.better_base == PARAMETRIC
    assert r.max_inside(PARAMETRIC) < 1.0


def test_figure_shows_every_held_out_loop(tmp_path):
    from matplotlib.image import imread

    from hystctl.figures.static import plot_static_validation

    r = static_validation(_hem_loops([2.5e4, 5e4, 1e5]), SMALL_QUAD, SMALL_DENSITY)
    path = plot_static_validation(r, tmp_path / "static.png")
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    height, width = imread(path).shape[:2]
    assert width > 3 * height  # one panel per loop and the bar chart, side by side
    assert sorted(p.name for p in tmp_path.iterdir()) == ["static.png"]


@pytest.mark.slow
def test_measured_verdict_survives_round_off(measured_validation):
    # the house rule: M perturbed at 1e-12 (relative) must not move the inside flags, the
    # chosen penalty or the preferred base, and the errors only at round-off level
    from hystctl.io.data import read_dataset
    from tests.conftest import MEASURED

    rng = np.random.default_rng(0)
    shaken = [e.with_(magnetization=e.magnetization * (1 + 1e-12 * rng.standard_normal(len(e))))
              for e in read_dataset(MEASURED / "m130-27s-steel")]
    a, b = measured_validation("m130-27s-steel"), static_validation(shaken)
    assert a.better_base == b.better_base and a.density.penalty == b.density.penalty
    for x, y in zip(a.loops, b.loops, strict=True):
        assert x.inside == y.inside
        for key in ("parametric_fit", "nonparametric_fit", "parametric_heldout",
                    "nonparametric_heldout"):
            assert getattr(x, key) == pytest.approx(getattr(y, key), rel=1e-4), key
