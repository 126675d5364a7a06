"""Verdict stability of ``diagnose`` and of the fit's identifiability calls (issue 8).

A verdict -- the diagnosed cause with every candidate's status, and a fit's
non-identifiable directions, weak directions and which parameters get an interval --
must not change under round-off-level changes of its input or of the arithmetic:

(a) every data channel (t, H, M, strain) times 1 + 1e-12 N(0, 1) (seeded);
(b) the files given in reverse order;
(c) another BLAS thread count (threadpoolctl);
(d) another OpenBLAS kernel: a subprocess with ``OPENBLAS_CORETYPE=Prescott`` set
    before numpy loads, running the CLI with ``--json`` on the written files
    (the subprocess checks that its OpenBLAS runs another kernel than the test's, so
    the variant cannot pass without switching).

Fast (``make test``; about 25 s of CPU: two diagnoses): the HEM null set (seed 1)
under (d), and a 16 x 16 HEM fit with a null direction under (a)-(d).
Slow (``make test-slow``): the sensor-delay set (seed 1) under (a)-(d); (a)
and (b) over every effect set of the diagnosis sweep (6 effects x seeds 1000-1002)
and the first 4 null seeds, (c) and (d) over seed 1000 of each effect and the
bench's thermal set (seed 1), (a) and (b) over five Jiles-Atherton sets found on a
density refitted with the cause (and (d) over two of them), (a)-(d) over the
Bouc-Wen null whose creep is refuted (seed 2007) and the Bouc-Wen nulls 2000 and 2032
(whose verdicts moved under (a) until the evidence read the model's holds), and the
``configs/fit.yaml`` fit command under (a), (c), (d); with
tests/test_diagnosis.py's null sweep, 13 min wall with ``-n 2`` on a machine loaded
by other jobs (load average about 7).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from threadpoolctl import threadpool_info, threadpool_limits

from hystctl.diagnosis.engine import diagnose
from hystctl.diagnosis.sweep import CATALOGUED, dataset, effect_spec, null_spec
from hystctl.diagnosis.synthetic import SyntheticSpec
from hystctl.fitting import FitParameter, fit_model
from hystctl.io.data import write_experiment
from hystctl.measurements import Experiment
from hystctl.models.hem import HomogenizedEnergyModel
from hystctl.models.parameters import TERFENOL_D, QuadratureSettings
from tests.kernels import other_kernel_env

REPO = Path(__file__).resolve().parents[1]
RELATIVE_NOISE = 1e-12



# -- the perturbations ---------------------------------------------------------------------
def perturbed(experiments: list[Experiment], seed: int = 0) -> list[Experiment]:
    """Every channel times 1 + 1e-12 N(0, 1): round-off-level noise on the data."""
    rng = np.random.default_rng(seed)

    def jitter(x):
        return None if x is None else x * (1.0 + RELATIVE_NOISE * rng.standard_normal(x.size))

    return [e.with_(field=jitter(e.field), magnetization=jitter(e.magnetization),
                    time=jitter(e.time), strain=jitter(e.strain)) for e in experiments]


def other_thread_count() -> int:
    """A BLAS thread count different from the one numpy's BLAS uses now."""
    now = max((p["num_threads"] for p in threadpool_info() if p["user_api"] == "blas"),
              default=1)
    return 1 if now > 1 else 2


def in_subprocess(args: list[str], env: dict[str, str | None]) -> str:
    """Run ``python -c ...`` (args[0]) in a fresh interpreter with ``env`` added (a None
    value removes the variable); stdout."""
    full = {k: v for k, v in {**os.environ, **env}.items() if v is not None}
    out = subprocess.run([sys.executable, *args], cwd=REPO, env=full, capture_output=True,
                         text=True, timeout=300, check=False)
    assert out.returncode == 0, out.stderr[-2000:]
    return out.stdout


def default_kernels() -> list[str]:
    """The OpenBLAS kernels (``architecture``) this process runs."""
    import scipy.linalg  # noqa: F401  (loads scipy's BLAS too, if it has its own)

    return sorted({p.get("architecture") for p in threadpool_info()
                   if p.get("internal_api") == "openblas"})


def kernel_check() -> str:
    """Python code that fails unless every OpenBLAS of the subprocess runs another kernel.

    ``OPENBLAS_CORETYPE=Prescott`` selects the oldest x86-64 kernel the library was
    built with (``Katmai`` in numpy's wheels): SSE only, other blocking and sums.
    """
    return ("from threadpoolctl import threadpool_info; import numpy, scipy.linalg; "
            "arch = sorted({p.get('architecture') for p in threadpool_info() "
            "if p.get('internal_api') == 'openblas'}); "
            f"assert arch and not set(arch) & set({default_kernels()!r}), arch; ")


# -- diagnosis -----------------------------------------------------------------------------
def diagnosis_verdict(result) -> dict:
    """The decision: the cause and every candidate's status."""
    return {"cause": result.cause,
            "status": {c.cause: c.status for c in result.candidates}}


def json_verdict(summary: dict) -> dict:
    return {"cause": summary["cause"],
            "status": {row["cause"]: row["status"] for row in summary["candidates"]}}


def cli_verdict(experiments: list[Experiment], folder: Path) -> dict:
    """``hystctl diagnose FOLDER --json`` under the other OpenBLAS kernel."""
    data = folder / "data"
    data.mkdir(parents=True)
    for e in experiments:
        write_experiment(data / f"{e.name}.csv", e)
    code = (kernel_check() + "import sys; from hystctl.cli import main; "
            f"sys.exit(main(['diagnose', {str(data)!r}, '--out', {str(folder / 'out')!r}, "
            "'--json']))")
    return json_verdict(json.loads(in_subprocess(["-c", code], other_kernel_env())))


def check_diagnosis(spec: SyntheticSpec, variants: tuple[str, ...], tmp_path: Path,
                    expected: str | None = None, generator: str = "hem") -> None:
    experiments = dataset(generator, spec).experiments
    result = diagnose(experiments)
    base = diagnosis_verdict(result)
    if expected is not None:
        assert base["cause"] == expected, [c.row() for c in result.candidates]
        assert (0 < result.gain <= 1) == (expected != "none")
    for variant in variants:
        if variant == "perturbed":
            got = diagnosis_verdict(diagnose(perturbed(experiments)))
        elif variant == "reversed":
            got = diagnosis_verdict(diagnose(experiments[::-1]))
        elif variant == "threads":
            with threadpool_limits(limits=other_thread_count(), user_api="blas"):
                got = diagnosis_verdict(diagnose(experiments))
        else:
            got = cli_verdict(experiments, tmp_path / variant)
        assert got == base, (variant, base, got)


def test_null_diagnosis_is_stable_under_another_kernel(tmp_path: Path) -> None:
    # fast form: another OpenBLAS kernel, as another machine would run it, on the
    # cheapest full diagnosis (a null: every candidate refitted and judged, none named;
    # about 8 s in process); the delay set runs (a)-(d) in the slow form below, and
    # every sweep set there
    check_diagnosis(SyntheticSpec(effect="none", seed=1), ("kernel",), tmp_path, "none")


@pytest.mark.slow
def test_delay_diagnosis_is_stable(tmp_path: Path) -> None:
    check_diagnosis(SyntheticSpec(effect="sensor_delay", seed=1),
                    ("perturbed", "reversed", "threads", "kernel"), tmp_path, "sensor_delay")


# -- fit: identifiable / not identifiable --------------------------------------------------
Q16 = QuadratureSettings(16, 16)


def fit_loops(seed: int = 3) -> list[Experiment]:
    """Two noisy 16 x 16 HEM loops (amplitudes 8e4 and 3e4 A/m, 0.5 % noise)."""
    rng = np.random.default_rng(seed)
    model = HomogenizedEnergyModel(TERFENOL_D, Q16)
    out = []
    for amp, name in ((8e4, "major"), (3e4, "minor")):
        t = np.arange(600) / 480.0
        h = amp * np.sin(2 * np.pi * t)
        m = model.magnetization(h)
        m = m + 0.005 * np.ptp(m) * rng.standard_normal(m.size)
        out.append(Experiment(name=name, field=h, magnetization=m, time=t))
    return out


def _build(v: dict[str, float]) -> HomogenizedEnergyModel:
    return HomogenizedEnergyModel(replace(
        TERFENOL_D, density_scale=v["C"], reciprocal_slope=v["eta"], remanence=v["M_R"],
        coercive_field_mean=v["Hc_bar"], coercive_spread=v["b"]), Q16)


FIT_PARAMETERS = [FitParameter("C", 2.6e-8, 1e-9, 1e-6), FitParameter("eta", 13.0, 1.0, 100.0),
                  FitParameter("M_R", 3.5e4, 1e3, 1e6),
                  FitParameter("Hc_bar", 250.0, 10.0, 1e4),
                  FitParameter("b", 8e7, 1e6, 1e10)]


def fit_verdict(experiments: list[Experiment]) -> dict:
    """Null directions, weak directions (1e-2) by their loading parameters, and intervals."""
    res = fit_model(_build, FIT_PARAMETERS, experiments, use_strain=False)

    def loading(directions):
        return sorted(sorted(k for k, v in d.loadings.items() if abs(v) > 0.1)
                      for d in directions)

    return {"null": loading(res.identifiability.null_directions),
            "weak": loading(res.weak_directions(1e-2)),
            "interval": sorted(k for k, v in res.confidence.items() if v is not None)}


def test_fit_identifiability_is_stable() -> None:
    loops = fit_loops()
    base = fit_verdict(loops)
    # C, eta, M_R enter only through C/eta and C M_R: one null direction, no intervals
    assert base["null"] == [["C", "M_R", "eta"]], base
    assert not {"C", "eta", "M_R"} & set(base["interval"])
    assert fit_verdict(perturbed(loops)) == base
    assert fit_verdict(loops[::-1]) == base
    with threadpool_limits(limits=other_thread_count(), user_api="blas"):
        assert fit_verdict(loops) == base
    code = (kernel_check() + "import json; from tests.test_verdict_stability_diag import "
            "fit_loops, fit_verdict; print(json.dumps(fit_verdict(fit_loops())))")
    assert json.loads(in_subprocess(["-c", code], other_kernel_env())) == base


def fit_command_verdict(summary: dict) -> dict:
    """``hystctl fit`` JSON: weak directions (status, parameters) and who gets an interval."""
    return {"weak": sorted((d["status"], sorted(d["parameters"]))
                           for d in summary["weak_directions"]),
            "interval": sorted(k for k, v in summary["confidence"].items() if v is not None),
            "identifiable": sorted(k for k, v in summary["identifiable_confidence"].items()
                                   if v is not None)}


def run_fit_command(experiments=None) -> dict:
    """The ``hystctl fit`` of ``configs/fit.yaml`` in-process, on the given fit data."""
    from hystctl.experiments.fit import FitConfig, run_fit, synthetic_experiments
    from hystctl.io.config import load_config

    config = load_config(FitConfig, REPO / "configs" / "fit.yaml")
    generated = synthetic_experiments(config) if experiments is None else experiments
    summary = run_fit(config, generated[:1], generated[1:]).summary()
    return json.loads(json.dumps(summary, default=float))


@pytest.mark.slow
def test_fit_command_verdict_is_stable(tmp_path: Path) -> None:
    # configs/fit.yaml: Hc_bar's direction sits at a relative singular value just under
    # rcond (1e-3), so its call is the one round-off could flip
    from hystctl.experiments.fit import FitConfig, synthetic_experiments
    from hystctl.io.config import load_config

    generated = synthetic_experiments(load_config(FitConfig, REPO / "configs" / "fit.yaml"))
    base = fit_command_verdict(run_fit_command(generated))
    assert fit_command_verdict(run_fit_command(perturbed(generated))) == base
    with threadpool_limits(limits=other_thread_count(), user_api="blas"):
        assert fit_command_verdict(run_fit_command(generated)) == base
    code = (kernel_check() + "import sys; from hystctl.cli import main; "
            f"sys.exit(main(['fit', 'configs/fit.yaml', '--out', {str(tmp_path / 'f.h5')!r}, "
            "'--json']))")
    got = json.loads(in_subprocess(["-c", code], other_kernel_env()))
    assert fit_command_verdict(got) == base


# -- slow: the diagnosis sweep sets --------------------------------------------------------
# Every catalogued effect at seeds 1000-1002 (white noise), as ``hystctl
# diagnose-sweep --generator hem`` runs them: each must be named, and named again under the
# variants.  (Thermal seeds 1000 and 1001 were known misses until the creep was also
# refitted on the density with kT/V, docs/diagnosis.md; they are named since.)
SWEEP = [(e, k) for e in CATALOGUED for k in range(3)]
KNOWN_MISSES: dict[tuple[str, int], str] = {
    # (effect, seed) -> the verdict named instead, with the measured reason.  Empty: HEM
    # thermal 1002, listed here as `none` while a row on a density was named by its gain
    # composed with the free density's, is named since rows are judged by their own
    # scores against the parametric base (Candidate.vs_base; the full sweep of
    # 2026-12-24, fifth session: HEM thermal 6/6).
}


@pytest.mark.slow
@pytest.mark.parametrize(("effect", "seed"), SWEEP)
def test_each_catalogued_effect_is_named_stably(effect: str, seed: int, tmp_path: Path) -> None:
    variants = ("perturbed", "reversed") + (("threads", "kernel") if seed == 0 else ())
    check_diagnosis(effect_spec(effect, seed), variants, tmp_path,
                    KNOWN_MISSES.get((effect, seed), effect))


# The Jiles-Atherton sets first named through the density refitted with the cause (the
# sweep of 2026-12-18): thermal 1001 and 1004 (below the wider kT/V bound), offset 1000,
# 1003 and 1005 (the offset fitted with the density); the first of each also under the
# other OpenBLAS kernel.
JA_JOINT = [("thermal_relaxation", 1), ("thermal_relaxation", 4), ("sensor_offset", 0),
            ("sensor_offset", 3), ("sensor_offset", 5)]


@pytest.mark.slow
@pytest.mark.parametrize(("effect", "seed"), JA_JOINT)
def test_jiles_atherton_sets_found_on_a_refitted_density_are_stable(
        effect: str, seed: int, tmp_path: Path) -> None:
    first = (effect, seed) in (("thermal_relaxation", 1), ("sensor_offset", 0))
    check_diagnosis(effect_spec(effect, seed), ("perturbed", "reversed")
                    + (("kernel",) if first else ()), tmp_path, effect, generator="ja")


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(4))
def test_null_diagnosis_is_stable(seed: int, tmp_path: Path) -> None:
    check_diagnosis(null_spec(seed), ("perturbed", "reversed"), tmp_path, "none")


@pytest.mark.slow
def test_bench_thermal_set_is_stable(tmp_path: Path) -> None:
    # the bench's set (seed 1): once named three ways (in-process, from files, README)
    check_diagnosis(SyntheticSpec(effect="thermal_relaxation", seed=1),
                    ("perturbed", "reversed", "threads", "kernel"), tmp_path)


# The Bouc-Wen sets first named through the density refitted with the delay (delay 2),
# or because a rate-proportional gain may rest on the fastest drive (delay 5, rate 5)
# (2026-12-24, sixth session); the first also under the other OpenBLAS kernel.
BW_JOINT = [("sensor_delay", 2), ("sensor_delay", 5), ("rate_dependence", 5)]


@pytest.mark.slow
@pytest.mark.parametrize(("effect", "seed"), BW_JOINT)
def test_bouc_wen_sets_found_on_the_fastest_drive_are_stable(
        effect: str, seed: int, tmp_path: Path) -> None:
    first = (effect, seed) == BW_JOINT[0]
    check_diagnosis(effect_spec(effect, seed), ("perturbed", "reversed")
                    + (("kernel",) if first else ()), tmp_path, effect, generator="bw")


@pytest.mark.slow
def test_bouc_wen_null_whose_creep_is_refuted_is_stable(tmp_path: Path) -> None:
    # BW null 2007: `none` since its creep row is refuted by the same model with its
    # holds flat (2026-12-25, eleventh session; the refutation's quantile +0.9 %, the
    # nearest to zero of the verdicts pinned here), so under every variant
    check_diagnosis(null_spec(7), ("perturbed", "reversed", "threads", "kernel"), tmp_path,
                    "none", generator="bw")


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 32])
def test_bouc_wen_nulls_whose_holds_broke_under_round_off_are_stable(
        seed: int, tmp_path: Path) -> None:
    # BW nulls 2000 and 2032 were `none` as given and named thermal_relaxation times
    # 1 + 1e-12 N(0, 1) (strict xfails, twelfth session): the model-free evidence found
    # its holds by a 1e-12-of-the-range step rule, so the round-off broke each hold into
    # pieces whose drifts hinted a creep (2000: thermal score 1.0 -> 9.4, the creep
    # nominated by that hint and accepted +27.2 %; 2032: a creep row on the relay
    # density built for the hint, +6.5 %).  The evidence now reads the model's holds
    # (drift.holds = coordinates.hold_runs; tests/test_lab_conditions.py), and both
    # sets stay `none` under every variant.  2032's parametric creep refit still ends
    # 0.20 % of training cost above its base (`failed`).
    check_diagnosis(null_spec(seed), ("reversed", "threads", "perturbed", "kernel"),
                    tmp_path, "none", generator="bw")
