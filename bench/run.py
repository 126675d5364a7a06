"""Run every benchmark module ``bench/bench_*.py`` and write one JSON file.

Each module defines ``run() -> dict`` returning flat keys (ratios against a
reference measured in the same process, and times).  Speeds are ratios because
these machines are noisy; an absolute time alone means little.
"""

from __future__ import annotations

import argparse
import importlib
import json
import pkgutil
import platform
import sys
import time
from pathlib import Path

import bench
from hystctl.runtime import numerics_provenance, pinned_threads, requested_threads


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--out", default="results/bench.json")
    parser.add_argument("--only", nargs="*", help="module names to run, e.g. bench_model")
    parser.add_argument("--threads", default=None,
                        help="BLAS/OpenMP threads (default HYSTCTL_THREADS or 1)")
    args = parser.parse_args(argv)
    with pinned_threads(requested_threads(args.threads)):
        return _run_all(args)


def _run_all(args: argparse.Namespace) -> int:
    results: dict = {
        "machine": {"python": platform.python_version(), "platform": platform.platform(),
                    **numerics_provenance()},
    }
    names = sorted(
        m.name for m in pkgutil.iter_modules(bench.__path__) if m.name.startswith("bench_")
    )
    for name in names:
        if args.only and name not in args.only:
            continue
        t0 = time.perf_counter()
        module = importlib.import_module(f"bench.{name}")
        print(f"[bench] {name} ...", file=sys.stderr, flush=True)
        results[name.removeprefix("bench_")] = module.run()
        results[name.removeprefix("bench_")]["bench_wall_s"] = time.perf_counter() - t0
    # Flatten the headline keys to the top level for scripts.
    for section in list(results):
        if section != "machine" and isinstance(results[section], dict):
            for key, value in results[section].items():
                if key != "bench_wall_s":
                    results.setdefault(key, value)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(results, indent=2, sort_keys=True) + "\n")
    print(f"[bench] wrote {out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
