"""The diagnosis sweep (``hystctl diagnose-sweep``): scoring, bookkeeping, CLI, report.

Fast tests score hand-made rows (no diagnosis), check the spec order and seeds, and run
one tiny real sweep through the CLI (one effect, ``sensor_offset``, and one null set per
generator: 4 diagnoses).  Which cause a tiny sweep names is not asserted (that is what
the sweep measures); that the rows, matrices, file and report agree with each other is.
Slow: one of those sets again in this process, and every effect at one seed plus 4 null
seeds for both generators.
"""

from __future__ import annotations

import io
import json
from contextlib import redirect_stdout
from pathlib import Path

import numpy as np
import pytest

from hystctl.cli import main
from hystctl.diagnosis import sweep as sw
from hystctl.diagnosis.catalogue import NONE
from hystctl.diagnosis.engine import DiagnosisSettings
from hystctl.diagnosis.generators.jiles_atherton import JASpec
from hystctl.diagnosis.synthetic import SyntheticSpec
from hystctl.errors import ConfigError
from hystctl.experiments.report import build_report
from hystctl.io.hdf5 import read_result, write_result
from hystctl.results import sweep as sweep_result


def _row(generator: str, effect: str, cause: str, seed: int = 0) -> dict:
    return {"generator": generator, "effect": effect, "seed": seed, "noise": "white",
            "cause": cause, "seconds": 1.0}


def _full(generator: str, misses: dict[str, int], fps: int, confuse: str | None = None):
    """Rows of a full-size sweep: each effect 6 seeds, ``misses[e]`` of them named none."""
    rows = []
    for e in sw.CATALOGUED:
        for k in range(sw.FULL_SEEDS):
            cause = NONE if k < misses.get(e, 0) else e
            rows.append(_row(generator, e, cause, 1000 + k))
    if confuse is not None:
        rows[-1] = _row(generator, sw.CATALOGUED[-1], confuse, 1005)
    rows += [_row(generator, NONE, "sensor_delay" if k < fps else NONE, 2000 + k)
             for k in range(sw.FULL_NULL_SEEDS)]
    return rows


def _verdicts(g: sw.GeneratorSweep) -> dict[str, bool]:
    return {c.name: c.passed for c in g.criteria}


# -- scoring ------------------------------------------------------------------------------
def test_scoring_map() -> None:
    assert set(sw.ACCEPTED) == {*sw.CATALOGUED, NONE}
    assert sw.is_correct("lognormal_coercivity", "density_shape")
    assert sw.is_correct("lognormal_coercivity", "lognormal_coercivity")
    assert not sw.is_correct("rate_dependence", "density_shape")
    assert not sw.is_correct("rate_dependence", "sensor_delay")
    assert not sw.is_correct(NONE, "density_shape")
    # a miss is not a confusion, a null false positive is not one either
    assert not sw.is_confusion("sensor_delay", NONE)
    assert not sw.is_confusion(NONE, "sensor_delay")
    assert sw.is_confusion("rate_dependence", "sensor_delay")
    assert not sw.is_confusion("lognormal_coercivity", "density_shape")


def test_static_form_of_a_foreign_family_is_no_false_positive() -> None:
    # A Jiles-Atherton loop is no normal-density HEM loop, so on JA data density_shape
    # is true of every set (sweep.FOREIGN_STATIC): right on a null, no confusion on an
    # effect set, and the effect counts as named when it is in also.  On HEM data, whose
    # static form is the model's own, it stays a false positive.
    assert sw.FOREIGN_STATIC == {"ja", "bw"}
    assert sw.is_correct(NONE, "density_shape", "ja")
    assert not sw.is_correct(NONE, "density_shape", "hem")
    assert not sw.is_correct(NONE, "density_shape", "ja", ["sensor_delay"])
    assert not sw.is_correct("sensor_offset", "density_shape", "ja")
    assert sw.is_correct("sensor_offset", "density_shape", "ja", ["sensor_offset"])
    assert not sw.is_correct("sensor_offset", "density_shape", "hem", ["sensor_offset"])
    assert not sw.is_confusion("sensor_offset", "density_shape", "ja")
    assert sw.is_confusion("sensor_offset", "density_shape", "hem")
    assert sw.is_confusion("sensor_offset", "sensor_delay", "ja")


def test_a_further_cause_beside_the_hidden_one_is_reported_not_scored() -> None:
    # a rate set naming rate_dependence with sensor_delay in also is right (the rate is
    # named) and no confusion, but the delay is said (GeneratorSweep.extra); the static
    # form of a foreign family and the parts of a compound are not "further"
    assert sw.extra_causes("rate_dependence", "rate_dependence", "hem",
                           ["sensor_delay"]) == ("sensor_delay",)
    assert sw.extra_causes("sensor_delay", "density_shape", "ja", ["sensor_delay"]) == ()
    assert sw.extra_causes("sensor_delay", "density_shape", "hem",
                           ["sensor_delay"]) == ("density_shape",)
    assert sw.extra_causes("rate_dependence+sensor_delay", "rate_dependence", "hem",
                           ["sensor_delay"]) == ()
    assert sw.extra_causes("lognormal_coercivity", "density_shape") == ()
    rows = [{**_row("hem", "rate_dependence", "rate_dependence"), "also": ["sensor_delay"]},
            _row("hem", "rate_dependence", "rate_dependence", seed=1)]
    g = sw.score("hem", rows, 2, 0)
    assert g.hits["rate_dependence"] == 2 and g.confusions == ()
    assert [x["extra"] for x in g.extra] == [["sensor_delay"]]
    assert "naming a further cause beside the hidden one: 1" in sw.markdown(
        {"generators": {"hem": g.summary()}})


def test_matrix_bookkeeping_and_generators_kept_apart() -> None:
    rows = [_row("hem", "sensor_delay", "sensor_delay"), _row("hem", "sensor_delay", NONE),
            _row("ja", "sensor_delay", "rate_dependence"),
            _row("ja", "lognormal_coercivity", "density_shape"),
            _row("hem", NONE, NONE), _row("ja", NONE, "sensor_offset"), _row("ja", NONE, NONE)]
    hem, ja = (sw.score(g, rows, 2, 2) for g in ("hem", "ja"))
    assert hem.effects == ("sensor_delay", NONE)
    assert ja.effects == ("lognormal_coercivity", "sensor_delay", NONE)
    assert hem.matrix["sensor_delay"]["sensor_delay"] == 1
    assert hem.matrix["sensor_delay"][NONE] == 1
    assert hem.hits == {"sensor_delay": 1, NONE: 1} and hem.confusions == ()
    assert (hem.null_runs, hem.false_positives, hem.false_positive_rate) == (1, 0, 0.0)
    # a cause outside the catalogue gets its own column, before none
    assert ja.columns[-2:] == ("density_shape", NONE)
    assert ja.hits["lognormal_coercivity"] == 1
    assert ja.confusions == ({"effect": "sensor_delay", "seed": 0, "noise": "white",
                              "cause": "rate_dependence"},)
    assert (ja.null_runs, ja.false_positives, ja.false_positive_rate) == (2, 1, 0.5)
    for g in (hem, ja):
        assert sum(sum(r.values()) for r in g.matrix.values()) == sum(g.runs.values())
        assert g.seconds == sum(1.0 for r in rows if r["generator"] == g.generator)


def test_nulls_naming_the_static_form_are_counted_beside_the_criterion() -> None:
    # JA nulls naming density_shape alone are right (test above) and counted apart;
    # anything else named, as the cause or in also, is a false positive.  The same
    # rows made by the HEM: every named null is a false positive.
    rows = [_row("ja", NONE, "density_shape"), _row("ja", NONE, "density_shape"),
            {**_row("ja", NONE, "density_shape"), "also": ["sensor_delay"]},
            _row("ja", NONE, "sensor_offset"), _row("ja", NONE, NONE)]
    g = sw.score("ja", rows, 0, 5)
    assert (g.false_positives, g.static_form_nulls) == (2, 2)
    assert g.hits[NONE] == 3 and g.summary()["static_form_nulls"] == 2
    text = sw.markdown({"generators": {"ja": g.summary()}})
    assert "besides them, 2 named only `density_shape`" in text
    assert "2 more named only `density_shape`" in {c.name: c.detail for c in g.criteria}[
        "false_positives"]
    assert not _verdicts(g)["false_positives"]  # 2 of 5 is more than 5 %
    h = sw.score("hem", [{**r, "generator": "hem"} for r in rows], 0, 5)
    assert (h.false_positives, h.static_form_nulls, h.hits[NONE]) == (4, 2, 1)
    # 40 JA nulls all naming the static form alone pass the criterion
    full = sw.score("ja", [_row("ja", NONE, "density_shape", 2000 + k)
                           for k in range(sw.FULL_NULL_SEEDS)], 0, sw.FULL_NULL_SEEDS)
    assert _verdicts(full)["false_positives"] and full.false_positives == 0


@pytest.mark.parametrize(("misses", "fps", "confuse", "expected"), [
    ({"sensor_delay": 1}, 2, None, (True, True, True)),       # 5 of 6, 2 of 40: passes
    ({"sensor_delay": 2}, 2, None, (False, True, True)),      # 4 of 6
    ({}, 3, None, (True, True, False)),                       # 3 of 40 > 5 %
    ({}, 0, "rate_dependence", (True, False, True)),          # one confusion, still 5 of 6
])
def test_criteria_thresholds(misses, fps, confuse, expected) -> None:
    g = sw.score("ja", _full("ja", misses, fps, confuse), sw.FULL_SEEDS, sw.FULL_NULL_SEEDS)
    v = _verdicts(g)
    assert (v["named"], v["no_confusion"], v["false_positives"]) == expected
    assert all(c.full_size for c in g.criteria)


def test_small_sweep_is_not_full_size() -> None:
    rows = [_row("hem", e, e) for e in sw.CATALOGUED] + [_row("hem", NONE, NONE)]
    g = sw.score("hem", rows, 1, 1)
    assert all(_verdicts(g).values())
    assert not any(c.full_size for c in g.criteria)
    assert "smaller sweep" in sw.markdown({"generators": {"hem": g.summary()}})
    # no null sets: the false-positive criterion cannot pass
    g = sw.score("hem", rows[:-1], 1, 0)
    assert not _verdicts(g)["false_positives"] and g.false_positive_rate != 0.0


def test_field_noise_reaches_every_set_and_zero_is_the_sets_as_before() -> None:
    # --field-noise: the lab condition on the field channel of each generated set (the
    # issue's sweep covers a noisy field channel); 0 gives the same specs, hence the
    # same run-engine keys and data, as before the option existed
    plain = sw.SweepSettings(generators=("hem", "bw"), effects=("sensor_delay",), seeds=1,
                             null_seeds=1)
    noisy = sw.SweepSettings(generators=("hem", "bw"), effects=("sensor_delay",), seeds=1,
                             null_seeds=1, field_noise=0.005)
    assert sw.specs(plain) == sw.specs(sw.SweepSettings(
        generators=("hem", "bw"), effects=("sensor_delay",), seeds=1, null_seeds=1,
        field_noise=0.0))
    for (g, a), (_, b) in zip(sw.specs(plain), sw.specs(noisy), strict=True):
        clean, rough = sw.dataset(g, sw.synthetic_spec(a)), sw.dataset(g, sw.synthetic_spec(b))
        for e, f in zip(clean.experiments, rough.experiments, strict=True):
            spread = float(np.std(f.field - e.field)) / float(np.ptp(np.concatenate(
                [x.field for x in clean.experiments])))
            assert 0.004 < spread < 0.006, (g, e.name, spread)


def test_specs_order_seeds_and_noise() -> None:
    config = sw.SweepSettings(generators=("hem", "ja"), effects=("sensor_delay", "sensor_offset"),
                              seeds=2, null_seeds=3, effect_noise="ar1")
    jobs = sw.specs(config)
    assert len(jobs) == config.runs() == 2 * (2 * 2 + 3)
    assert [g for g, _ in jobs] == ["hem"] * 7 + ["ja"] * 7
    hem = [s for g, s in jobs if g == "hem"]
    assert all(isinstance(s, SyntheticSpec) for s in hem)
    assert all(isinstance(s, JASpec) for g, s in jobs if g == "ja")
    assert [(s.effect, s.seed, s.noise) for s in hem] == [
        ("sensor_delay", 1000, "ar1"), ("sensor_delay", 1001, "ar1"),
        ("sensor_offset", 1000, "ar1"), ("sensor_offset", 1001, "ar1"),
        (NONE, 2000, "ar1"), (NONE, 2001, "white"), (NONE, 2002, "ar1")]


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"generators": ("hem", "xx")}, "--generator 'xx'"),
    ({"generators": ()}, "--generator"),
    ({"generators": ("ja", "ja")}, "each generator once"),
    ({"effects": ("density",)}, "--effect 'density'"),
    ({"seeds": 0, "null_seeds": 0}, "nothing to run"),
    ({"seeds": -1}, "--seeds -1"),
    ({"jobs": 0}, "--jobs 0"),
    ({"effect_noise": "pink"}, "--effect-noise 'pink'"),
    ({"field_noise": -0.01}, "--field-noise -0.01"),
    ({"field_noise": float("nan")}, "--field-noise nan"),
    ({"field_noise": 0.5}, "--field-noise 0.5"),
])
def test_bad_settings(kwargs, match) -> None:
    with pytest.raises(ConfigError, match=match):
        sw.SweepSettings(**kwargs)


# -- real tiny sweeps -----------------------------------------------------------------
QUICK = DiagnosisSettings(quadrature_points=16, causes=["sensor_offset"])
"""The settings of ``tiny_cli``'s config file."""
TINY = ["--generator", "both", "--effect", "sensor_offset", "--seeds", "1", "--null-seeds", "1"]


@pytest.fixture(scope="module")
def tiny_cli(tmp_path_factory) -> tuple[int, dict, Path]:
    """``diagnose-sweep`` over both generators, one effect and one null set, 2 workers."""
    folder = tmp_path_factory.mktemp("sweep")
    # the command's plumbing, not its verdicts (tests/test_diagnosis*.py and make all
    # judge those): 16 x 16 relays and the one cause hidden, which skips the static
    # validation (only density_shape uses it)
    cfg = folder / "quick.yaml"
    cfg.write_text("diagnose:\n  quadrature_points: 16\n  causes: [sensor_offset]\n")
    buf = io.StringIO()
    with redirect_stdout(buf):
        code = main(["diagnose-sweep", str(cfg), *TINY, "--jobs", "2", "--out",
                     str(folder / "diagnose-sweep.h5"), "--json"])
    return code, json.loads(buf.getvalue()), folder


def test_cli_json_and_result_file(tiny_cli) -> None:
    code, summary, folder = tiny_cli
    assert code == 0
    assert set(summary["generators"]) == {"hem", "ja"} and summary["runs"] == 4
    assert [(r["generator"], r["effect"], r["seed"]) for r in summary["rows"]] == [
        ("hem", "sensor_offset", 1000), ("hem", NONE, 2000),
        ("ja", "sensor_offset", 1000), ("ja", NONE, 2000)]
    # workers run with one BLAS thread
    assert {r["blas_threads"] for r in summary["rows"]} == {1}
    for g, s in summary["generators"].items():
        mine = [r for r in summary["rows"] if r["generator"] == g]
        assert s["effects"] == ["sensor_offset", NONE]
        for r in mine:
            assert s["matrix"][r["effect"]][r["cause"]] == 1
            assert r["correct"] == sw.is_correct(r["effect"], r["cause"], g, r["also"])
        assert s["false_positives"] == sum(not r["correct"] for r in mine
                                           if r["effect"] == NONE)
    tree = read_result(folder / "diagnose-sweep.h5")
    attrs = tree["@attrs"]
    assert attrs["command"] == "diagnose-sweep" and attrs["hystctl_version"]
    assert attrs["seed"] == 1000 and attrs["config_hash"]
    assert tree["config"]["sweep"]["effects"] == ["sensor_offset"]
    assert "nominate_z" in tree["config"]["diagnose"]
    table = tree["rows"]
    assert table["@attrs"]["rows"] == 4
    assert [c.decode() for c in table["cause"]] == [r["cause"] for r in summary["rows"]]
    assert all(json.loads(c) is not None for c in table["candidates"])
    # the file's matrices and verdicts are the command's
    back = sweep_result.read(folder / "diagnose-sweep.h5")
    for g, s in summary["generators"].items():
        for key in ("effects", "columns", "matrix", "hits", "runs", "null_runs",
                    "false_positives", "static_form_nulls", "criteria", "confusions"):
            assert back["generators"][g][key] == s[key], (g, key)


@pytest.mark.slow
def test_in_process_row_is_the_workers_row(tiny_cli) -> None:
    # the JA null set diagnosed in this process (one BLAS thread) and in a worker: the
    # same verdict and the same candidates (slow: a diagnosis costs 10-30 s of CPU)
    _, summary, folder = tiny_cli
    config = sw.SweepSettings(generators=("ja",), effects=("sensor_offset",), seeds=0,
                              null_seeds=1, jobs=1)
    (row,) = sw.run_sweep(config, QUICK).rows
    worker = summary["rows"][-1]
    stored = json.loads(read_result(folder / "diagnose-sweep.h5")["rows"]["candidates"][-1])
    assert (row["generator"], row["effect"], row["seed"]) == ("ja", NONE, 2000)
    assert (row["cause"], row["also"]) == (worker["cause"], worker["also"])
    assert [c["cause"] for c in row["candidates"]] == [c["cause"] for c in stored]


def test_report_renders_the_sweep(tiny_cli, tmp_path: Path, capsys) -> None:
    _, summary, folder = tiny_cli
    assert main(["report", str(folder), "--out", str(tmp_path / "r.md"), "--json"]) == 0
    verdicts = json.loads(capsys.readouterr().out)["diagnose_sweep"]
    assert verdicts == {g: {n: c["passed"] for n, c in s["criteria"].items()}
                        for g, s in summary["generators"].items()}
    text = (tmp_path / "r.md").read_text()
    assert "## Diagnosis sweep (`hystctl diagnose-sweep`)" in text
    for g in ("hem", "ja"):
        assert f"**Generator `{g}`**" in text
    assert "| `sensor_offset` |" in text and "* false_positives: **" in text
    # absent file: no section
    bare = build_report({}, {}, make_all_seconds=None, bench=None, config_notes={})
    assert "Diagnosis sweep" not in bare


@pytest.mark.parametrize(("args", "match"), [
    (["--seeds", "0", "--null-seeds", "0"], "nothing to run"),
    (["--generator", "preisach"], "--generator 'preisach'"),
    (["--effect", "eddy"], "--effect 'eddy'"),
    (["--effect-noise", "pink"], "--effect-noise"),
    (["--field-noise", "-1"], "--field-noise -1"),
])
def test_cli_bad_input_exit_2(args, match, tmp_path: Path, capsys) -> None:
    out = tmp_path / "s.h5"
    assert main(["diagnose-sweep", *args, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert match in err and err.count("\n") == 1 and "Traceback" not in err
    assert not out.exists() and list(tmp_path.iterdir()) == []


def test_report_refuses_a_foreign_file(tmp_path: Path, capsys) -> None:
    write_result(tmp_path / "diagnose-sweep.h5", {"generators": {"hem": {"x": 1}}},
                 sw.SweepSettings(), None, "other")
    assert main(["report", str(tmp_path), "--out", str(tmp_path / "r.md")]) == 2
    assert "not a diagnose-sweep result" in capsys.readouterr().err


@pytest.mark.slow
def test_moderate_sweep_both_generators() -> None:
    # every effect at seed 1000 and null seeds 2000-2003 per generator: the bookkeeping
    # holds at this size, and no hidden effect is named as another catalogued cause
    # (the "no cause confused with another", which a miss does not break)
    result = sw.sweep(generators=("hem", "ja"), seeds=1, null_seeds=4, jobs=2)
    assert len(result.rows) == 2 * (len(sw.CATALOGUED) + 4)
    for name, g in result.generators.items():
        assert g.runs == {**{e: 1 for e in sw.CATALOGUED}, NONE: 4}
        assert sum(sum(r.values()) for r in g.matrix.values()) == 10
        assert g.confusions == (), (name, g.confusions)


@pytest.mark.parametrize("problem", ["out is a folder", "parent is a file", "bad config key"])
def test_cli_bad_output_or_config_before_computation(problem: str, tmp_path: Path,
                                                     capsys) -> None:
    out, extra, fragment = tmp_path / "s.h5", [], None
    if problem == "out is a folder":
        out.mkdir()
        fragment = "is a folder"
    elif problem == "parent is a file":
        (tmp_path / "blocker").write_text("x")
        out, fragment = tmp_path / "blocker" / "s.h5", "is a file, not a folder"
    else:
        (tmp_path / "c.yaml").write_text("diagnose:\n  nominate_zz: 2.0\n")
        extra, fragment = [str(tmp_path / "c.yaml")], "nominate_zz"
    assert main(["diagnose-sweep", *TINY, "--out", str(out), *extra]) == 2
    err = capsys.readouterr().err
    assert fragment in err and err.count("\n") == 1
    assert not (tmp_path / "s.h5").is_file()


def test_a_compound_set_is_named_when_both_its_causes_are() -> None:
    # The compound criterion: both causes named (the primary and `also`, or the
    # pair's own row); one of them alone is a miss, not a confusion; a third cause that
    # is neither is a confusion.
    pair = "rate_dependence+sensor_delay"
    assert pair in sw.COMPOUNDS and set(sw.HIDDEN) == {*sw.CATALOGUED, *sw.COMPOUNDS}
    assert sw.is_correct(pair, "rate_dependence", "hem", ["sensor_delay"])
    assert sw.is_correct(pair, "sensor_delay", "hem", ["rate_dependence"])
    assert sw.is_correct(pair, pair, "hem")
    assert sw.is_correct(pair, "density_shape", "ja", ["rate_dependence", "sensor_delay"])
    assert not sw.is_correct(pair, "rate_dependence", "hem")
    assert not sw.is_confusion(pair, "rate_dependence", "hem")
    assert sw.is_confusion(pair, "sensor_offset", "hem")
    assert not sw.is_confusion(pair, NONE, "hem")


def test_a_compound_needs_both_causes_in_four_of_six_seeds() -> None:
    rows = _full("hem", {}, 0)
    for effect, named in ((sw.COMPOUNDS[0], 4), (sw.COMPOUNDS[1], 3)):
        causes = effect.split("+")
        rows += [{**_row("hem", effect, causes[0], 1000 + k),
                  "also": [causes[1]] if k < named else []} for k in range(sw.FULL_SEEDS)]
    g = sw.score("hem", rows, sw.FULL_SEEDS, sw.FULL_NULL_SEEDS)
    assert g.hits[sw.COMPOUNDS[0]] == 4 and g.hits[sw.COMPOUNDS[1]] == 3
    named = next(c for c in g.criteria if c.name == "named")
    assert not named.passed and f"{sw.COMPOUNDS[1]} 3/6" in named.detail
    assert sw.COMPOUNDS[0] not in named.detail


def test_sweep_diagnosis_is_the_preset_of_diagnose_sweep(tiny_cli, capsys) -> None:
    # the preset writes <out>/diagnose-sweep.h5 with the store beside it: the same runs
    # (reused from tiny_cli's store) give the same rows and matrices
    _, summary, folder = tiny_cli
    capsys.readouterr()
    assert main(["sweep", "diagnosis", str(folder / "quick.yaml"), *TINY, "--workers", "1",
                 "--out", str(folder), "--json"]) == 0
    preset = json.loads(capsys.readouterr().out)

    def untimed(rows: list[dict]) -> list[dict]:
        return [{k: v for k, v in r.items() if k != "seconds"} for r in rows]

    assert untimed(preset["rows"]) == untimed(summary["rows"])
    for g, s in summary["generators"].items():
        assert {k: v for k, v in preset["generators"][g].items() if k != "seconds"} == \
            {k: v for k, v in s.items() if k != "seconds"}
    assert main(["sweep", "diagnosis", "--vary", "seed=1,2", "--out", str(folder)]) == 2


def test_a_set_that_raises_is_a_failed_row() -> None:
    spec = sw.null_spec(0)
    job = sw.SweepSet("hem", spec)
    row = sw.failed_row(job, "ValueError: no")
    assert (row["cause"], row["correct"], row["error"]) == (sw.FAILED, False, "ValueError: no")
    assert (row["effect"], row["seed"]) == (spec.effect, spec.seed)
