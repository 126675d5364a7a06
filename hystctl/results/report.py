"""What ``hystctl report`` reads from a results folder, through the result schemas.

:func:`collect` reads every result file in the folder tree (but the run engine's
``store``) by the command its provenance names: each simulation (its ``.h5`` through
:mod:`hystctl.results.simulate`, labelled by :func:`hystctl.experiments.runs.run_label`
from its stored config, model files, structure, design, case and controller kind, or the
one-line ``.err`` of a run that could not run), each inversion and each diagnosis; the
paper's six runs are the simulations whose provenance says they are.  Beside them: the
studies (:mod:`hystctl.results.study`), the diagnosis sweep
(:mod:`hystctl.results.sweep`), the bench's JSON summary and the ``make all`` start
stamp, the 50 Hz runs and studies of ``results/feedforward`` and ``results/2dof`` (make
milling-50hz), the repetitive runs, and the tuned design's mismatch studies in
``results/robust`` (make robust).
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hystctl.errors import DataFormatError
from hystctl.experiments.report import KINDS
from hystctl.experiments.runs import run_label
from hystctl.experiments.study import STUDIES
from hystctl.io.hdf5 import ATTRS, read_attrs, stored_list
from hystctl.results import invert as invert_result
from hystctl.results import simulate as simulate_result
from hystctl.results import study as study_result
from hystctl.results import sweep as sweep_result
from hystctl.simulation.closed_loop import CASES


@dataclass(frozen=True)
class ResultsFolder:
    """Everything the report is built from (plain data, as the schemas' readers give it)."""

    simulations: dict[tuple[str, str], dict[str, Any]]
    studies: dict[str, dict[str, Any]]
    sweep: dict[str, Any] | None
    diagnoses: dict[str, dict[str, Any]]
    bench: dict[str, Any] | None
    make_all_seconds: float | None
    feedforward: dict[tuple[str, str], dict[str, Any]] | None = None
    feedforward_studies: dict[str, dict[str, Any]] | None = None
    robust_mismatch: dict[str, dict[str, Any]] | None = None
    two_dof: dict[tuple[str, str], dict[str, Any]] | None = None
    two_dof_studies: dict[str, dict[str, Any]] | None = None
    repetitive: dict[str, Any] | None = None
    runs: tuple[dict[str, Any], ...] = ()
    inverses: tuple[dict[str, Any], ...] = ()


def _guarded(path: Path, read):
    try:
        return read(path)
    except OSError as exc:
        raise DataFormatError(f"{path}: not a readable HDF5 result ({exc}); rerun make all") \
            from None


def _sim_record(results: Path, path: Path, data: dict[str, Any]) -> dict[str, Any]:
    """What the report keeps of one simulate result (``data``: its reader's), with its
    :class:`~hystctl.experiments.runs.RunLabel` from the file's own provenance."""
    rel = path.relative_to(results).as_posix()
    figures = [p.name for p in (path.with_suffix(".png"),
                                path.with_name(path.stem + "-loops.png")) if p.exists()]
    return {"metrics": data["metrics"], "attrs": data["attrs"],
            "config": data["config"], "figures": figures,
            "samples": data["series"]["t"].size,
            "convergence": data["convergence"],
            "diagnostics": data["diagnostics"],
            "settled": (data["settled"].scalars()
                        if data["settled"] is not None else None),
            "ensemble": (data["ensemble"].summary()
                         if data["ensemble"] is not None else None),
            "verdict": data["attrs"].get("verdict"),
            "learning": data.get("learning"), "warnings": data["warnings"],
            "label": run_label(rel, data["attrs"], data["config"], data["structure"])}


def _simulations(results: Path, prefix: str = "sim",
                 scanned: dict[str, dict[str, Any]] | None = None
                 ) -> dict[tuple[str, str], dict[str, Any]]:
    """The ``<prefix>-<case>-<kind>`` runs of ``results``: ``sim`` (make simulate) or
    ``sim50`` (make milling-50hz, in ``results/feedforward``); from ``scanned`` (the
    records of :func:`scan_simulations`, by file) where given."""
    sims: dict[tuple[str, str], dict[str, Any]] = {}
    pairs = [(c, k) for c in CASES for k in KINDS] + [("case-iii", f"{k}-ii-design")
                                                      for k in KINDS]
    for case, kind in pairs:
        stem = f"{prefix}-{case}-{kind}"
        h5, err = results / f"{stem}.h5", results / f"{stem}.err"
        if err.exists() and err.read_text().strip():
            sims[(case, kind)] = {"error": err.read_text().strip().splitlines()[-1]
                                  .removeprefix("hystctl: error: ")}
        elif h5.exists():
            record = (scanned or {}).get(str(h5))
            sims[(case, kind)] = record or _sim_record(results, h5,
                                                       _guarded(h5, simulate_result.read))
    return sims


def _paper_runs(results: Path, scanned: dict[str, dict[str, Any]]
                ) -> dict[tuple[str, str], dict[str, Any]]:
    """The paper's runs by (case, kind), chosen by their provenance
    (:attr:`~hystctl.experiments.runs.RunLabel.paper`): ``sim-<case>-<kind>.h5`` when it
    is one, else the first paper run of that case and kind in the folder; the case ii
    design's case iii run under ``(case-iii, <kind>-ii-design)``.  A file of the paper's
    name that ran another model or structure is none of them.  A run that could not run
    is its ``.err`` line, as before."""
    sims = {key: sim for key, sim in _simulations(results, "sim", scanned).items()
            if "error" in sim or sim["label"].paper
            or (key[1].endswith("-ii-design") and sim["label"].paper_model
                and sim["label"].structure == "1dof")}
    for record in scanned.values():
        label = record["label"]
        if label.paper_model and label.structure == "1dof":
            key = ((label.case, label.kind) if label.paper else
                   (label.case, f"{label.kind}-ii-design") if label.case == "case-iii"
                   and label.design == "ii" else None)
            if key is not None:
                sims.setdefault(key, record)
    return sims


def scan_simulations(results: Path, files: dict[Path, str]) -> dict[str, dict[str, Any]]:
    """Every simulate result among ``files`` (path -> the command that wrote it), read and
    labelled (:func:`_sim_record`), by path."""
    return {str(path): _sim_record(results, path, _guarded(path, simulate_result.read))
            for path, command in files.items() if command.split(" ")[0] == "simulate"}


#: Folders of a results tree that hold no results of their own: the run engine's
#: content-addressed store (JSON records) and hidden folders.
SKIPPED_FOLDERS = ("store",)


def result_files(results: Path) -> dict[Path, str]:
    """Every ``.h5`` result in the folder tree, with the ``command`` that wrote it (its
    provenance); files no hystctl command wrote are left out."""
    files = {}
    for path in sorted(results.rglob("*.h5")):
        rel = path.relative_to(results).parts
        if any(p.startswith(".") or p in SKIPPED_FOLDERS for p in rel[:-1]) or \
                rel[-1].startswith("."):
            continue
        command = _guarded(path, read_attrs)[ATTRS].get("command")
        if isinstance(command, str) and command:
            files[path] = command
    return files


def _inverses(results: Path, files: dict[Path, str]) -> tuple[dict[str, Any], ...]:
    """Every ``hystctl invert`` result: its summary (root attributes), Algorithm 1's
    errors, the config's material and the model file, by path."""
    out = []
    for path, command in files.items():
        if command != "invert":
            continue
        tree = _guarded(path, invert_result.read)
        config = tree.get("config") if isinstance(tree.get("config"), dict) else {}
        out.append({"path": path.relative_to(results).as_posix(),
                    "attrs": tree.get(ATTRS, {}),
                    "algorithm1": tree.get("algorithm1", {}).get(ATTRS, {}),
                    "material": config.get("material")})
    return tuple(out)


def _diagnoses(results: Path, files: dict[Path, str]) -> dict[str, dict[str, Any]]:
    """Every ``hystctl diagnose`` result, in the form of its ``--json`` summary (what the
    report shows of it), by its folder (``diagnose-mnzn`` for
    ``results/diagnose-mnzn/diagnose.h5``); then the ``diagnose*.json`` summaries of a
    folder none of whose results is there."""
    found: dict[str, dict[str, Any]] = {}
    for path, command in files.items():
        if command != "diagnose":
            continue
        tree = _guarded(path, lambda p: read_attrs(p, ("base", "extended")))
        attrs = tree[ATTRS]
        rel = path.relative_to(results)
        name = rel.parent.as_posix() if rel.parent.parts else rel.stem
        found[name] = {"cause": attrs.get("cause"), "evidence": attrs.get("evidence", ""),
                       "gain": attrs.get("gain"), "regime": attrs.get("regime", "-"),
                       "holdout": stored_list(attrs.get("holdout")),
                       "base": tree.get("base", {}).get(ATTRS, {}),
                       "extended": tree.get("extended", {}).get(ATTRS, {}),
                       "source": rel.as_posix()}
    for path in sorted(results.glob("diagnose*.json")):
        d = json.loads(path.read_text())
        if isinstance(d, dict) and "cause" in d and "evidence" in d \
                and path.stem not in found:  # not diagnose-synth's
            found[path.stem] = d
    return found


def _studies(results: Path) -> dict[str, dict[str, Any]]:
    out: dict[str, dict[str, Any]] = {}
    for name in STUDIES:
        path = results / f"study-{name}.h5"
        if not path.exists():
            continue
        data = _guarded(path, study_result.read)
        out[name] = {"rows": data["rows"], "summary": data["summary"],
                     "figures": [p.name for p in sorted(results.glob(f"study-{name}*.png"))]}
    return out


def _sweep(path: Path) -> dict[str, Any] | None:
    """The diagnosis sweep's result (None when ``make diagnose-sweep`` has not run)."""
    if not path.exists():
        return None
    return _guarded(path, sweep_result.read)


def _repetitive(results: Path, scanned: dict[str, dict[str, Any]]) -> dict[str, Any] | None:
    """The repetitive runs and mismatch studies (make repetitive-50hz, repetitive-1hz);
    ``-off`` studies and ``sim1off`` runs are the same structure without the repetitive
    part (make repetitive-1hz runs them beside)."""
    fast, slow = results / "repetitive", results / "repetitive-1hz"
    if not fast.is_dir() and not slow.is_dir():
        return None
    mismatch: dict[tuple[str, str, str], dict[str, Any]] = {}
    off: dict[tuple[str, str, str], dict[str, Any]] = {}
    for folder, rate in ((fast, "50 Hz"), (slow, "1 Hz")):
        for case in ("ii", "iii"):
            for kind in KINDS:
                for found, tag in ((mismatch, ""), (off, "-off")):
                    path = folder / f"study-mismatch-{case}-{kind}{tag}.h5"
                    if path.exists():
                        found[(rate, case, kind)] = _guarded(path, study_result.read)["summary"]
    return {"sims": _simulations(fast, "sim50", scanned) if fast.is_dir() else {},
            "mismatch": mismatch, "mismatch_off": off,
            "sims_1hz": _simulations(slow, "sim1", scanned) if slow.is_dir() else {},
            "sims_1hz_off": _simulations(slow, "sim1off", scanned) if slow.is_dir() else {}}


def collect(results: Path) -> ResultsFolder:
    """Read every result the report uses from the folder ``results``."""
    if not results.is_dir():
        raise DataFormatError(f"{results}: no such results folder; run make all first")
    stamp = results / "make-all.start"
    elapsed = None
    if stamp.exists():
        try:
            elapsed = time.time() - float(stamp.read_text().strip())
        except ValueError:
            elapsed = None
    bench_path = results / "bench.json"
    bench = json.loads(bench_path.read_text()) if bench_path.exists() else None
    files = result_files(results)
    scanned = scan_simulations(results, files)
    fast = results / "feedforward"
    two = results / "2dof"
    robust = {}
    for kind in KINDS:
        path = results / "robust" / f"study-mismatch-{kind}.h5"
        if path.exists():
            robust[kind] = _guarded(path, study_result.read)["summary"]
    return ResultsFolder(_paper_runs(results, scanned), _studies(results),
                         _sweep(results / "diagnose-sweep.h5"), _diagnoses(results, files),
                         bench, elapsed,
                         _simulations(fast, "sim50", scanned) if fast.is_dir() else None,
                         _studies(fast) if fast.is_dir() else None, robust or None,
                         _simulations(two, "sim50", scanned) if two.is_dir() else None,
                         _studies(two) if two.is_dir() else None,
                         _repetitive(results, scanned), tuple(scanned.values()),
                         _inverses(results, files))
