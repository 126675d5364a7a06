"""The decision rule of ``diagnose`` (hystctl/diagnosis/stages/rule.py) and its
leave-one-file-out scores (stages/folds.py).

The rule's numbers are checked against what its definition gives on constructed block
sums (no model involved), and the fold refits against closed-form leave-one-out least
squares (numpy's lstsq), an independent computation.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from hystctl.diagnosis.causes.base import RATE_CONTROL
from hystctl.diagnosis.stages import folds
from hystctl.diagnosis.stages.folds import BLOCKS, FoldScores
from hystctl.diagnosis.stages.prepare import Scorer
from hystctl.diagnosis.stages.rule import ALPHA, STRICTER, against_control, judge
from hystctl.fitting import FitParameter
from hystctl.measurements import Experiment


def _scores(per_file_blocks, method="m") -> FoldScores:
    b = np.asarray(per_file_blocks, dtype=float)
    return FoldScores(tuple(f"f{k}.csv" for k in range(b.shape[0])), b, method)


def _noisy(files: int, scale: np.ndarray, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return scale[:, None] * rng.chisquare(50, size=(files, BLOCKS)) / 50.0


def test_no_change_never_clears() -> None:
    ref = _scores(_noisy(5, np.ones(5), 1))
    j = judge(ref, ref, (), 0.02, "the base")
    assert j.gain == pytest.approx(0.0, abs=1e-15)
    assert not j.cleared
    assert "gain under 2%" in j.line()


def test_gain_is_the_pooled_heldout_rmse_ratio() -> None:
    # definition: G = 1 - sqrt(sum SSE_c / sum SSE_r); per file 1 - sqrt(SSE_c,k / SSE_r,k)
    r = _noisy(4, np.array([1.0, 2.0, 3.0, 4.0]), 2)
    c = r * np.array([0.25, 1.0, 1.0, 0.64])[:, None]
    j = judge(_scores(c), _scores(r), (), 0.02, "b")
    assert j.gain == pytest.approx(1 - np.sqrt(c.sum() / r.sum()), rel=1e-12)
    assert j.per_file["f0.csv"] == pytest.approx(0.5, rel=1e-12)
    assert j.per_file["f3.csv"] == pytest.approx(0.2, rel=1e-12)


def test_overwhelming_gain_clears_whatever_the_contrary_evidence() -> None:
    # a 90 % gain in every block: every bootstrap draw is far above zero, so three
    # contrary pieces (tail 5e-5) do not stop it: evidence lowers confidence, never vetoes
    r = _noisy(4, np.ones(4), 3)
    j = judge(_scores(0.01 * r), _scores(r), ("fingerprint", "plausible", "loop_area"),
              0.02, "b")
    assert j.level == pytest.approx(ALPHA / STRICTER**3)
    assert j.cleared


def test_gain_in_some_files_only_counts_where_it_is() -> None:
    # creep is visible in the two dwell files only; the five loops are unchanged: every
    # file is in every draw, so the pooled gain is seen (file resampling would drop the
    # dwells from 9 % of the draws)
    r = _noisy(7, np.ones(7), 4)
    c = r.copy()
    c[:2] *= 0.5
    j = judge(_scores(c), _scores(r), (), 0.02, "b")
    assert j.gain == pytest.approx(1 - np.sqrt(c.sum() / r.sum()), rel=1e-12)
    assert j.gain > 0.05 and j.cleared


def test_a_gain_may_rest_on_one_file_only_where_the_cause_is_confined() -> None:
    # one file carries the whole gain (a creep seen in one hold, a density shape in the
    # smallest loop, or a spurious offset fitted to one loop): without that file nothing
    # is left, so it fails "no single file decides" -- unless the cause's physics
    # confines it to that file (its shows_in); then the check looks at the others
    r = _noisy(7, np.ones(7), 9)
    c = r.copy()
    c[6] *= 0.1
    plain = judge(_scores(c), _scores(r), (), 0.02, "b")
    assert plain.rests_on == "f6.csv" and plain.one_file and not plain.cleared
    confined = judge(_scores(c), _scores(r), (), 0.02, "b", confined=("f6.csv",))
    assert confined.rests_on != "f6.csv" and not confined.one_file and confined.cleared
    assert confined.confined == ("f6.csv",)
    assert "may rest on f6.csv" in confined.line()
    # nor with contrary evidence: a gain on one file is believed only where nothing
    # speaks against it
    against = judge(_scores(c), _scores(r), ("fingerprint",), 0.02, "b", confined=("f6.csv",))
    assert against.rests_on == "f6.csv" and not against.cleared and against.confined == ()
    # confinement to another file does not let it through
    other = judge(_scores(c), _scores(r), (), 0.02, "b", confined=("f0.csv",))
    assert other.rests_on == "f6.csv" and not other.cleared


def test_contrary_evidence_makes_the_test_stricter() -> None:
    # a small, noisy gain: a lower quantile with three contrary pieces (same draws)
    rng = np.random.default_rng(5)
    r = rng.chisquare(4, size=(3, BLOCKS))
    c = r * (1 - 0.08 + 0.1 * rng.standard_normal(r.shape)).clip(0.5, 1.5)
    plain = judge(_scores(c), _scores(r), (), 0.02, "b")
    strict = judge(_scores(c), _scores(r), ("fingerprint", "lag", "plausible"), 0.02, "b")
    assert strict.bound < plain.bound
    assert plain.gain == strict.gain


def test_interval_widens_when_the_files_disagree() -> None:
    # the same pooled gain, once spread over every block, once carried by scattered
    # blocks: the second interval is wider
    r = np.ones((4, BLOCKS))
    even = judge(_scores(0.81 * r), _scores(r), (), 0.02, "b")
    c = r.copy()
    c[:, ::4] = 0.81 * 4 - 3 * 1.0  # a quarter of the blocks carry the whole change
    c = np.maximum(c, 1e-6)
    uneven = judge(_scores(c), _scores(r), (), 0.02, "b")
    assert uneven.high - uneven.low > even.high - even.low


def test_same_draws_on_every_call() -> None:
    r = _noisy(3, np.ones(3), 6)
    c = 0.9 * _noisy(3, np.ones(3), 7)
    a, b = judge(_scores(c), _scores(r), (), 0.02, "b"), judge(_scores(c), _scores(r), (),
                                                                0.02, "b")
    assert a == b


def test_files_must_match() -> None:
    r = _scores(np.ones((2, BLOCKS)))
    other = FoldScores(("a.csv", "b.csv"), np.ones((2, BLOCKS)), "m")
    with pytest.raises(ValueError, match="held-out files differ"):
        judge(other, r, (), 0.02, "b")


class _Line:
    """M = a H + b M_s: linear in (a, b), so its refit has a closed form."""

    def __init__(self, v):
        self.a, self.b = v["a"], v["b"]

    def magnetization(self, field, time=None):
        return self.a * np.asarray(field) + self.b * 1e3

    def strain(self, m):
        raise NotImplementedError


@pytest.mark.parametrize("log", [False, True])
def test_parametric_folds_equal_closed_form_leave_one_out(log: bool) -> None:
    # reference: numpy lstsq on the other files for each held-out file (an independent
    # solver).  Tolerance 1 %: the fold's refit evaluates the model on the fit's lattice
    # (parameters rounded to 2^-11 of their coordinate here), and a held-out sum, not
    # being minimized, moves to first order with that rounding: 0.2 % on the file with
    # a 300 A/m offset, with 3 steps and with 30 alike (measured)
    rng = np.random.default_rng(8)
    exps = []
    for k, n in enumerate((120, 90, 150)):
        h = np.linspace(-1000.0, 1000.0, n) * (1 + 0.3 * k)
        m = 2.0 * h + 500.0 + 40.0 * rng.standard_normal(n) + 300.0 * (k == 2)
        exps.append(Experiment(f"f{k}", h, m, source=f"f{k}.csv"))
    scorer = Scorer(exps)
    params = [FitParameter("a", 2.0, 0.1, 10.0, log), FitParameter("b", 0.5, 0.01, 5.0, log)]
    rel = 1e-2
    # the folds start at the fit on every file, as in a diagnosis
    full = np.linalg.lstsq(np.vstack([np.column_stack([x.field, np.full(len(x), 1e3)])
                                      for x in exps]),
                           np.concatenate([x.magnetization for x in exps]), rcond=None)[0]
    got = folds.parametric(_Line, params, {"a": full[0], "b": full[1]}, exps, scorer)
    for k, e in enumerate(exps):
        others = [x for q, x in enumerate(exps) if q != k]
        a = np.vstack([np.column_stack([x.field, np.full(len(x), 1e3)]) for x in others])
        y = np.concatenate([x.magnetization for x in others])
        coef = np.linalg.lstsq(a, y, rcond=None)[0]
        res = (e.magnetization - (coef[0] * e.field + coef[1] * 1e3)) / scorer.m_range
        assert got.sse[k] == pytest.approx(float(res @ res), rel=rel)


def test_effect_is_the_improvement_in_noise_sigmas_on_its_best_file() -> None:
    # The definition on constructed sums: file 1's 1200 samples have a noise floor of
    # 1200 sigma^2; a candidate that removes 4 sigma^2 per sample there (an effect of
    # 2 sigma RMS) and less elsewhere has effect sqrt(4) = 2, to round-off.
    noise = np.array([1200.0, 1200.0, 1200.0])
    ref = FoldScores(("a.csv", "b.csv", "c.csv"), np.full((3, BLOCKS), 6000.0 / BLOCKS),
                     "m", noise)
    removed = np.array([1200.0, 4 * 1200.0, 0.0])
    cand = FoldScores(ref.labels, ref.blocks - removed[:, None] / BLOCKS, "m")
    assert judge(cand, ref, (), 0.02, "the base").effect == pytest.approx(2.0, rel=1e-12)
    # no noise estimate: not reported
    bare = FoldScores(ref.labels, ref.blocks, "m")
    assert np.isnan(judge(cand, bare, (), 0.02, "the base").effect)


def test_a_white_noise_residual_has_its_own_noise_floor() -> None:
    # folds.noise_floor is n sigma^2 from the residual's differences (the robust
    # estimate of hystctl.diagnosis.statistics.difference_noise): for 4000 samples of
    # unit white noise the MAD-based sigma has a relative standard error of about
    # 1.65 / sqrt(2 * 4000) = 2 %, so within 8 % of n, plus a smooth misfit 30 times
    # the noise that it must not see (it moves the estimate by a few %).
    rng = np.random.default_rng(7)
    e = rng.standard_normal(4000)
    smooth = 30.0 * np.sin(np.linspace(0.0, 6.0 * np.pi, 4000))
    assert folds.noise_floor(e) == pytest.approx(4000.0, rel=0.08)
    assert folds.noise_floor(e + smooth) == pytest.approx(4000.0, rel=0.08)


def test_a_gain_that_does_not_come_from_the_drive_rate_does_not_clear() -> None:
    # A rate cause's negative control (rule.against_control): the same held-out
    # predictions with every periodic file at one common rate.  Constructed sums: the
    # candidate gains 20 % on every file against the base.  (a) Its control at 16 Hz
    # predicts as well as it on the files that changes (the "rate" part changes nothing
    # that matters, a Bouc-Wen null's excess loss): it does not clear.  (b) Its control
    # is far worse on the changed files (a real loss): it clears.  Files f0, f1 are at
    # the control rate, so unchanged, and the test is over the other files only.
    r = _noisy(5, np.ones(5), 11)
    c = 0.64 * r
    same = c * (1.0 + 0.001 * _noisy(5, np.ones(5), 12))
    worse = c.copy()
    worse[2:] *= 4.0
    same[:2] = c[:2]  # f0, f1 at the control's rate: the candidate's own residual
    changed = np.arange(5) >= 2
    for ctrl, clears in ((same, False), (worse, True)):
        cand = FoldScores(_scores(c).labels, c, "m",
                          controls=(("at one rate", "16 Hz", ctrl, changed),))
        control = against_control(cand, (), 0.02)
        assert control.per_file.keys() == {"f2.csv", "f3.csv", "f4.csv"}
        assert "16 Hz" in control.reference
        j = judge(cand, _scores(r), (), 0.02, "b")
        assert j.cleared  # against the base alone it clears
        j = replace(j, control=control)
        assert j.cleared is clears
        if not clears:
            assert "does not come from its physics" in j.line()
            assert j.row()["control"]["gain"] == pytest.approx(control.gain)
    # several rates: each changed file's control is the mean of its sums over the
    # rates that change it (definition), here (worse + same) / 2 on f2-f4
    cand = FoldScores(_scores(c).labels, c, "m",
                      controls=(("at one rate", "1 Hz", worse, changed),
                                ("at one rate", "16 Hz", same, changed)))
    both = against_control(cand, (), 0.02)
    assert both.reference == "at one rate (1 Hz, 16 Hz)"
    mean = 0.5 * (worse[2:] + same[2:])
    assert both.gain == pytest.approx(1 - np.sqrt(c[2:].sum() / mean.sum()), rel=1e-12)
    assert against_control(_scores(c), (), 0.02) is None


def test_a_refutation_control_fails_a_row_only_where_it_predicts_better() -> None:
    # A control that takes out one consequence of the cause (Control.refutes: a creep's
    # drift in the holds).  Constructed sums: the row gains 20 % on every file against
    # the base.  Its control, each hold flat, on f2-f4: (a) as good as the row (the
    # drift is too small to matter; the sweep's HEM creep sets): the row clears, where
    # a control to beat would fail it; (b) 20 % worse: it clears; (c) better than the
    # row on every changed file (the data refute the drift: Bouc-Wen null 2007): it
    # fails, and its line says why.  The refutation is the rule with the two swapped:
    # the control's gain over the row, 1 - sqrt(SSE_row / SSE_control) inverted.
    r = _noisy(5, np.ones(5), 21)
    c = 0.64 * r
    changed = np.arange(5) >= 2
    same = c * (1.0 + 0.001 * _noisy(5, np.ones(5), 22))
    same[:2] = c[:2]
    worse, better = c * 1.44, c * 0.81
    worse[:2], better[:2] = c[:2], c[:2]
    j0 = judge(FoldScores(_scores(c).labels, c, "m"), _scores(r), (), 0.02, "b")
    assert j0.cleared
    for ctrl, clears in ((same, True), (worse, True), (better, False)):
        cand = FoldScores(_scores(c).labels, c, "m",
                          controls=(("each hold flat", "holds", ctrl, changed),))
        control = against_control(cand, (), 0.02, refutes=["each hold flat"])
        assert control.refutation
        assert control.gain == pytest.approx(
            1 - np.sqrt(ctrl[2:].sum() / c[2:].sum()), rel=1e-12)
        j = replace(j0, control=control)
        assert j.cleared is clears
        if not clears:
            assert "refute" in j.line() and j.row()["control"]["refutation"]
    # the same control not marked as a refutation must be beaten: (a) then fails
    cand = FoldScores(_scores(c).labels, c, "m",
                      controls=(("each hold flat", "holds", same, changed),))
    assert not replace(j0, control=against_control(cand, (), 0.02)).cleared


class _Rate:
    """M = a H + b dH/dt: the toy rate model of the control's time axis test."""

    def __init__(self, v):
        self.a, self.b = v["a"], v["b"]

    def magnetization(self, field, time=None):
        rate = np.gradient(np.asarray(field), time) if time is not None else 0.0
        return self.a * np.asarray(field) + self.b * rate

    def strain(self, m):
        raise NotImplementedError


def test_a_rate_control_drives_each_loop_of_a_shared_path_at_the_other_rates() -> None:
    # folds.parametric with the rate cause's control (causes.base.RATE_CONTROL): for each
    # drive rate of the set, a loop at another rate is predicted by its fold's model
    # with its time axis scaled by f / f_ref, i.e. at f_ref; a file at f_ref and a file
    # with no frequency (a dwell) keep their residual, and only loops along a field path
    # driven at two or more rates are retimed.  Reference: the toy model M = a H + b dH/dt
    # driven at 1 Hz predicts the 4 Hz loop's rate term a quarter of its size.
    exps = []
    for k, f in enumerate((1.0, 4.0, None)):
        t = np.linspace(0.0, 2.0 / (f or 1.0), 400)  # two cycles: one complete
        h = 1000.0 * np.sin(2 * np.pi * (f or 1.0) * t)
        meta = {"frequency_Hz": f"{f:g}"} if f else {}
        m = 2.0 * h + 0.5 * np.gradient(h, t) + 5.0 * np.cos(7.0 * t)
        exps.append(Experiment(f"f{k}", h, m, time=t, source=f"f{k}.csv", metadata=meta))
    assert {k: dict(v) for k, v in RATE_CONTROL.variants(exps).items()} == {
        "1 Hz": {1: 1.0}, "4 Hz": {0: 4.0}}
    # a loop with no partner at another rate (another amplitude) is not retimed
    small = Experiment("f3", 0.5 * exps[1].field, exps[1].magnetization, time=exps[1].time,
                       source="f3.csv", metadata={"frequency_Hz": "4"})
    assert 3 not in RATE_CONTROL.variants(exps + [small])["1 Hz"]
    assert RATE_CONTROL.variants(exps[:1] + exps[2:]) == {}
    scorer = Scorer(exps)
    params = [FitParameter("a", 2.0, 0.1, 10.0), FitParameter("b", 0.5, 0.01, 5.0)]
    got = folds.parametric(_Rate, params, {"a": 2.0, "b": 0.5}, exps, scorer, (RATE_CONTROL,))
    (w1, l1, at1, c1), (w4, l4, at4, c4) = got.controls
    assert c1.tolist() == [False, True, False] and c4.tolist() == [True, False, False]
    assert (l1, l4) == ("1 Hz", "4 Hz") and w1 == w4 == RATE_CONTROL.what
    np.testing.assert_array_equal(at1[[0, 2]], got.blocks[[0, 2]])
    np.testing.assert_array_equal(at4[[1, 2]], got.blocks[[1, 2]])
    # driven at 1 Hz the 4 Hz file's dH/dt term is a quarter: a far worse prediction
    assert at1[1].sum() > 10 * got.blocks[1].sum()


def test_the_offset_control_takes_the_offset_off_the_centred_major_loops() -> None:
    # causes.sensor_offset.CONTROL: the loops centred on H = 0 that are not minor loops
    # (a minor loop's centre depends on its history) get the model's reading without its
    # offset: SensorOffset's definition, M_obs = M + offset, read backwards (exact)
    from hystctl.diagnosis.causes.sensor_offset import CONTROL
    from hystctl.models.extensions import SensorOffset

    t = np.linspace(0.0, 2.0, 400)
    wave = np.sin(2 * np.pi * t)
    major = Experiment("major", 1e3 * wave, wave, time=t, source="major.csv")
    minor = Experiment("minor", 2e2 * wave, wave, time=t, source="minor.csv")
    biased = Experiment("biased", 1e3 * wave + 500.0, wave, time=t, source="biased.csv")
    ramp = Experiment("ramp", np.linspace(-1e3, 1e3, 400), wave, time=t, source="ramp.csv")
    (files,) = CONTROL.variants([major, minor, biased, ramp]).values()
    assert list(files) == [0]
    class _Inner:
        def magnetization(self, field, time=None, state=None):
            return 2.0 * np.asarray(field)

    got = CONTROL.predict(SensorOffset(_Inner(), 321.0), major, None)
    np.testing.assert_allclose(got, 2.0 * major.field, rtol=0, atol=1e-12)
