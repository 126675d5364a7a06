"""The perturbation pass over the diagnosis sweep: every sweep set diagnosed as generated
and with every data channel times 1 + 1e-12 N(0, 1) (the verdict-stability tests'
perturbation, :func:`tests.test_verdict_stability_diag.perturbed`), and the sets whose
verdict (the named cause and the accepted ``also`` causes) moves.

``make stability-pass`` runs it over the three generators (264 sets, each diagnosed
twice: about 2 hours on 2 processes).  A study, not a test: pytest does not collect
this module; the slow tests of tests/test_verdict_stability_diag.py pin a subset.

    python -m tests.stability_pass --generator all --jobs 2 --out results/stability-pass.json

Measured (thirteenth session, the perturbed half against the twelfth session's sweep,
whose kernel is bit for bit the same): 264 of 264 sets keep their verdict.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import sys
import time
from pathlib import Path


def _verdict(result) -> dict:
    return {"cause": result.cause, "also": sorted(a.cause for a in result.also if a.accepted)}


def one_set(job: tuple[str, object]) -> dict:
    """The verdict of one sweep set as generated and perturbed, and whether it moved."""
    from threadpoolctl import threadpool_limits

    from hystctl.diagnosis.engine import diagnose
    from hystctl.diagnosis.sweep import dataset
    from tests.test_verdict_stability_diag import perturbed

    generator, spec = job
    threadpool_limits(1)  # one BLAS thread a process, as the sweep's workers
    experiments = dataset(generator, spec).experiments
    t0 = time.perf_counter()
    plain = _verdict(diagnose(experiments))
    t1 = time.perf_counter()
    moved = _verdict(diagnose(perturbed(experiments)))
    return {"generator": generator, "effect": spec.effect, "seed": spec.seed,
            "verdict": plain, "perturbed": moved, "moved": plain != moved,
            "seconds": [t1 - t0, time.perf_counter() - t1]}


def main(argv: list[str] | None = None) -> int:
    from hystctl.diagnosis.sweep import SweepSettings, generator_set, specs

    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--generator", default="all", help="hem, ja, bw, both or all")
    parser.add_argument("--seeds", type=int, default=6)
    parser.add_argument("--null-seeds", type=int, default=40)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--out", type=Path, default=Path("results/stability-pass.json"))
    args = parser.parse_args(argv)
    jobs = specs(SweepSettings(generators=generator_set(args.generator), seeds=args.seeds,
                               null_seeds=args.null_seeds))
    rows: list[dict] = []
    with multiprocessing.get_context("fork").Pool(args.jobs) as pool:
        for row in pool.imap_unordered(one_set, jobs):
            rows.append(row)
            if row["moved"]:
                print(f"moved: {row['generator']} {row['effect']} {row['seed']}: "
                      f"{row['verdict']} -> {row['perturbed']}", file=sys.stderr)
    rows.sort(key=lambda r: (r["generator"], r["effect"], r["seed"]))
    summary = {"sets": len(rows), "moved": sum(r["moved"] for r in rows),
               "relative_noise": 1e-12, "rows": rows}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    tmp = args.out.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(summary, indent=1))
    tmp.replace(args.out)
    print(json.dumps({k: summary[k] for k in ("sets", "moved")}))
    return 1 if summary["moved"] else 0


if __name__ == "__main__":
    sys.exit(main())
