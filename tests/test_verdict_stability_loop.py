"""Verdict stability of the closed loop: a case's pass / fail must not flip under round-off.

The decision re-run here is what ``hystctl simulate`` states: ``result.verdict``
(the run's own pass / fail where its convergence check shows it converged, the
ensemble's otherwise, "undetermined" when the ensemble disagrees), whether the run
is converged (which decides whether one peak is reported as a result) and, in the
full form, the settled verdict (pass / fail of the settled peak, or "not settled").
It is re-run with

* (a) the model parameters (transducer (21) and the rod's HEM parameters) scaled by
  1 + 1e-12, and the plant's initial state perturbed by 1e-12 of the reference's
  magnitude (the size the ensembles use);
* (b) another BLAS thread count (threadpoolctl);
* (c) another OpenBLAS kernel, ``OPENBLAS_CORETYPE=Prescott``, which OpenBLAS reads
  only when it loads, so in a subprocess running the CLI with ``--json``;

and each must give the base run's decision.  The fast form (``make test``) is case ii
with the H2 design, without the settled run; the full form (``make test-slow``) is the
six Section 4 runs with every check.  The controllers are synthesized here with
configs/synth.yaml, as ``make synth`` does.
"""

from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from hystctl.experiments.simulate import DESIGN_FOR_CASE, SimulateConfig, run_checked_simulation
from hystctl.experiments.study import PERTURBABLE
from hystctl.io.config import to_mapping
from hystctl.io.controller import controller_tree
from hystctl.io.hdf5 import write_result
from tests.kernels import other_kernel_env

threadpoolctl = pytest.importorskip("threadpoolctl")  # a hystctl dependency (BLAS pinning)

REPO = Path(__file__).resolve().parents[1]
EPS = 1e-12
FAST = dataclasses.replace(SimulateConfig(), checks=dataclasses.replace(
    SimulateConfig().checks, no_tone=False, settled=False))
FULL = dataclasses.replace(SimulateConfig(), checks=dataclasses.replace(
    SimulateConfig().checks, no_tone=False))

_CONTROLLERS: dict = {}


def controller(kind: str, design: str):
    """The synthesized design (configs/synth.yaml), once per session."""
    if (kind, design) not in _CONTROLLERS:
        from hystctl.experiments.synth import SynthConfig, run_synth
        from hystctl.io.config import load_config

        synth = load_config(SynthConfig, REPO / "configs" / "synth.yaml")
        _CONTROLLERS[(kind, design)] = run_synth(synth, kind, design).synthesis.controller
    return _CONTROLLERS[(kind, design)]


def decision(res) -> tuple[str, bool, str]:
    """(verdict, converged, settled verdict) of one checked run."""
    st = res.settled
    settled = ("-" if st is None else "not settled" if not st.settled else
               "pass" if st.meets_tolerance else "fail")
    return res.verdict, bool(res.convergence.converged), settled


def perturbed_parameters(cfg: SimulateConfig) -> SimulateConfig:
    """``cfg`` with the transducer's and the rod's parameters scaled by 1 + EPS."""
    tr = {k: getattr(cfg.transducer, k) * (1 + EPS) for k in ("damping", "stiffness", "gain")}
    hem = {k: getattr(cfg.material, k) * (1 + EPS) for k in PERTURBABLE}
    return dataclasses.replace(cfg, transducer=dataclasses.replace(cfg.transducer, **tr),
                               material=dataclasses.replace(cfg.material, **hem))


def perturbed_state(cfg: SimulateConfig) -> np.ndarray:
    """A plant initial state of relative size EPS: y0 = EPS max|r|, y0' = EPS max|r| w_n."""
    return EPS * cfg.reference.magnitude * np.array([1.0, np.sqrt(cfg.transducer.stiffness)])


def cli_decision(tmp_path: Path, cfg: SimulateConfig, case: str, kind: str,
                 env: dict[str, str | None]) -> tuple[str, bool, str]:
    """The decision ``hystctl simulate --json`` states in a fresh process with ``env``
    added (a None value removes the variable)."""
    ctrl_file = tmp_path / f"synth-{kind}-{DESIGN_FOR_CASE[case]}.h5"
    write_result(ctrl_file, {"controller": controller_tree(controller(
        kind, DESIGN_FOR_CASE[case]))}, {"test": "verdict stability"}, None, "test")
    data = to_mapping(cfg)
    data["controllers"] = {"results_dir": str(tmp_path)}
    cfg_file = tmp_path / "sim.yaml"
    cfg_file.write_text(yaml.safe_dump(data))
    code = "import sys; from hystctl.cli import main; sys.exit(main(sys.argv[1:]))"
    proc = subprocess.run(
        [sys.executable, "-c", code, "simulate", case, str(cfg_file), "--controller", kind,
         "--out", str(tmp_path / "sim.h5"), "--json"],
        env={k: v for k, v in {**os.environ, **env}.items() if v is not None},
        capture_output=True, text=True, cwd=REPO, timeout=600)
    assert proc.returncode in (0, 3), proc.stderr
    out = json.loads(proc.stdout)
    settled = ("-" if out.get("settled") is None else "not settled" if not out["settled"]
               else "pass" if out["settled_meets_tolerance"] else "fail")
    return out["verdict"], bool(out["converged"]), settled


def check_stable(tmp_path: Path, cfg: SimulateConfig, case: str, kind: str) -> None:
    """Every perturbation of the module docstring gives the base decision."""
    k = controller(kind, DESIGN_FOR_CASE[case])
    with threadpoolctl.threadpool_limits(limits=1):
        base = decision(run_checked_simulation(cfg, case, k))
        got = {"parameters x (1 + 1e-12)": decision(run_checked_simulation(
                   perturbed_parameters(cfg), case, k)),
               "initial state 1e-12": decision(run_checked_simulation(
                   cfg, case, k, initial_state=perturbed_state(cfg)))}
    with threadpoolctl.threadpool_limits(limits=2):
        got["2 BLAS threads"] = decision(run_checked_simulation(cfg, case, k))
    got["another OpenBLAS kernel (CLI)"] = cli_decision(
        tmp_path, cfg, case, kind, other_kernel_env())
    flips = {name: d for name, d in got.items() if d != base}
    assert not flips, f"{case} / {kind}: base {base}, flipped under {flips}"


def test_case_ii_h2_verdict_is_stable_under_round_off_threads_and_kernel(
        tmp_path: Path) -> None:
    check_stable(tmp_path, FAST, "case-ii", "h2")


@pytest.mark.slow
@pytest.mark.parametrize("case", ["case-i", "case-ii", "case-iii"])
@pytest.mark.parametrize("kind", ["h2", "hinf"])
def test_section4_verdicts_are_stable(tmp_path: Path, case: str, kind: str) -> None:
    check_stable(tmp_path, FULL, case, kind)
