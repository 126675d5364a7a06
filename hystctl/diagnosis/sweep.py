"""Confusion matrix and null false-positive rate of ``diagnose`` on generated data sets.

``python -m hystctl.diagnosis.sweep [--seeds N] [--null-seeds N] [--jobs J]
[--samples-per-cycle S]`` generates, for every catalogued effect, data sets with
that effect hidden (seeds 1000.., white noise or ``--effect-noise ar1``) and null
sets (seeds 2000.., alternately white and AR(1) noise, rho 0.8), diagnoses each and prints the
confusion matrix (rows: hidden effect, columns: named cause) as Markdown and
the measured false-positive rate; ``--json`` prints one JSON object instead.
Pure numerics plus printing; no files are written.
"""

from __future__ import annotations

import argparse
import json
import time
from concurrent.futures import ProcessPoolExecutor

from hystctl.diagnosis.catalogue import NONE
from hystctl.diagnosis.engine import DiagnosisSettings, diagnose
from hystctl.diagnosis.synthetic import SyntheticSpec, generate

CATALOGUED = ("rate_dependence", "thermal_relaxation", "lognormal_coercivity",
              "quartic_magnetostriction", "sensor_delay", "sensor_offset")
COLUMNS = CATALOGUED + (NONE,)


def null_spec(seed: int, samples_per_cycle: int = 600) -> SyntheticSpec:
    """The k-th null set: seed 2000 + k, AR(1) noise for even k, white for odd [-]."""
    return SyntheticSpec(effect=NONE, seed=2000 + seed, noise="ar1" if seed % 2 == 0
                         else "white", samples_per_cycle=samples_per_cycle)


def effect_spec(effect: str, seed: int, samples_per_cycle: int = 600,
                noise: str = "white") -> SyntheticSpec:
    """The k-th set with ``effect`` hidden: seed 1000 + k, white noise by default [-]."""
    return SyntheticSpec(effect=effect, seed=1000 + seed, samples_per_cycle=samples_per_cycle,
                         noise=noise)


def run_one(spec: SyntheticSpec, settings: DiagnosisSettings | None = None) -> dict:
    """Generate and diagnose one set: {effect, seed, noise, cause, seconds, candidates}."""
    t0 = time.perf_counter()
    r = diagnose(generate(spec).experiments, settings)
    return {"effect": spec.effect, "seed": spec.seed, "noise": spec.noise, "cause": r.cause,
            "seconds": time.perf_counter() - t0, "regime": r.regime,
            "noise_rho_M": r.noise_rho_M,
            "candidates": [{k: c.row()[k] for k in ("cause", "status", "fingerprint",
                                                     "fingerprint_after", "holdout_z",
                                                     "gain", "criterion")}
                           for c in r.candidates if c.fit is not None]}


def sweep(seeds: int = 3, null_seeds: int = 20, jobs: int = 2,
          samples_per_cycle: int = 600, effect_noise: str = "white",
          settings: DiagnosisSettings | None = None) -> dict:
    """Run the sweep; return the rows, the confusion matrix and the null FPR."""
    specs = [effect_spec(e, k, samples_per_cycle, effect_noise)
             for e in CATALOGUED for k in range(seeds)]
    specs += [null_spec(k, samples_per_cycle) for k in range(null_seeds)]
    t0 = time.perf_counter()
    with ProcessPoolExecutor(max_workers=jobs) as pool:
        rows = list(pool.map(run_one, specs, [settings] * len(specs)))
    matrix = {e: {c: 0 for c in COLUMNS} for e in (*CATALOGUED, NONE)}
    for r in rows:
        matrix[r["effect"]][r["cause"] if r["cause"] in COLUMNS else NONE] += 1
    nulls = [r for r in rows if r["effect"] == NONE]
    fp = sum(r["cause"] != NONE for r in nulls)
    return {"rows": rows, "matrix": matrix, "null_runs": len(nulls), "false_positives": fp,
            "false_positive_rate": fp / max(len(nulls), 1),
            "seconds": time.perf_counter() - t0}


def markdown(result: dict) -> str:
    """The confusion matrix as a Markdown table (rows hidden, columns named)."""
    head = "| hidden \\ named | " + " | ".join(f"`{c}`" for c in COLUMNS) + " |"
    lines = [head, "|" + " --- |" * (len(COLUMNS) + 1)]
    for e, row in result["matrix"].items():
        lines.append(f"| `{e}` | " + " | ".join(str(row[c]) for c in COLUMNS) + " |")
    lines.append("")
    lines.append(f"Null false-positive rate: {result['false_positives']}/{result['null_runs']}"
                 f" = {result['false_positive_rate']:.1%}; wall time {result['seconds']:.0f} s.")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=3, help="seeds per catalogued effect")
    ap.add_argument("--null-seeds", type=int, default=20, help="null seeds")
    ap.add_argument("--jobs", type=int, default=2, help="worker processes")
    ap.add_argument("--samples-per-cycle", type=int, default=600)
    ap.add_argument("--effect-noise", default="white", choices=("white", "ar1"),
                    help="noise of the effect sets (null sets alternate)")
    ap.add_argument("--nominate-z", type=float, default=None,
                    help="override DiagnosisSettings.nominate_z")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    a = ap.parse_args(argv)
    settings = (None if a.nominate_z is None
                else DiagnosisSettings(nominate_z=a.nominate_z))
    result = sweep(a.seeds, a.null_seeds, a.jobs, a.samples_per_cycle, a.effect_noise,
                   settings)
    if a.json:
        print(json.dumps({k: v for k, v in result.items()}))
    else:
        for r in result["rows"]:
            print(f"{r['effect']:26s} seed {r['seed']:5d} {r['noise']:5s} -> {r['cause']:26s} "
                  f"{r['seconds']:.1f} s")
        print(markdown(result))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
