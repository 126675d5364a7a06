"""HDF5 layout of a ``hystctl synth`` result: :func:`tree` / :func:`write`, :func:`read`.

Root attributes ``kind``, ``case``, ``gamma``; groups ``controller``
(:mod:`hystctl.io.controller`: A, B, C, D with ``kind``, ``gamma``; input e [m],
output u [A/m]), ``plant`` (the scaled generalized plant (23)), ``state_counts``,
``frequency_response`` (S, S_d, the loop, sigma(T) and the weights on the analysis
grid), ``assumptions`` (A1-A5), ``riccati``, ``summary`` and, for H-infinity,
``gamma_search``.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

from hystctl.experiments.synth import SynthResult
from hystctl.io.controller import controller_tree
from hystctl.io.hdf5 import write_result
from hystctl.results.common import read_tree


def tree(result: SynthResult) -> dict[str, Any]:
    """The result tree for :func:`hystctl.io.hdf5.write_result`."""
    summary = result.summary()
    a, s, gp = result.analysis, result.synthesis, result.plant
    weights = result.weight_responses()
    out = {
        "@attrs": {"kind": result.kind, "case": result.case, "gamma": s.gamma},
        "controller": controller_tree(s.controller),
        "plant": {
            "@attrs": {"u_scale": gp.u_scale, "e_scale": gp.e_scale,
                       "inputs": "r, d, n, s, u_s", "outputs": "e_hat, u_hat, e_s",
                       "state_labels": list(gp.state_labels)},
            "A": gp.A, "B1": gp.B1, "B2": gp.B2, "C1": gp.C1, "C2": gp.C2,
            "D11": gp.D11, "D12": gp.D12, "D21": gp.D21, "D22": gp.D22,
        },
        "state_counts": {"@attrs": dataclasses.asdict(result.counts)},
        "frequency_response": {
            "frequency": a.frequency, "S": a.S, "Sd": a.Sd, "loop": a.L, "sigma_T": a.sigma_T,
            **{f"weight_{k}": v for k, v in weights.items()},
        },
        "assumptions": {c.name: {"@attrs": dataclasses.asdict(c)} for c in result.assumptions},
        "riccati": {r.name: {"@attrs": dataclasses.asdict(r)} for r in s.riccati},
        "summary": {"@attrs": {k: v for k, v in summary.items()
                               if not isinstance(v, dict)} | {"margins": a.margins}},
    }
    if s.history:
        out["gamma_search"] = {"gamma": [g for g, _ in s.history],
                               "feasible": [int(ok) for _, ok in s.history]}
    return out


def write(path: str | Path, result: SynthResult, config: Any) -> Path:
    """Write the result file atomically (:func:`hystctl.io.hdf5.write_result`)."""
    return write_result(path, tree(result), config, None,
                        f"synth --{result.kind} --case {result.case}")


def read(path: str | Path) -> dict[str, Any]:
    """The tree of a synth result.

    Its controller, as python-control's ``StateSpace`` with kind and gamma:
    :func:`hystctl.io.controller.read_controller`.

    A file another command wrote is refused in one line (DataFormatError).

    Returns
    -------
    dict
        ``controller``, ``plant``, ``frequency_response``, ``assumptions``, ...;
        ``kind``, ``case`` and ``gamma`` under ``"@attrs"``.

    Examples
    --------
    >>> import pathlib, tempfile
    >>> from hystctl import SynthConfig, read_synth, run_synth
    >>> from hystctl.results import synth as synth_result
    >>> config = SynthConfig()
    >>> path = pathlib.Path(tempfile.mkdtemp()) / "synth-hinf-ii.h5"
    >>> _ = synth_result.write(path, run_synth(config, "hinf", "ii"), config)
    >>> attrs = read_synth(path)["@attrs"]
    >>> attrs["kind"], attrs["case"], bool(attrs["gamma"] > 0)
    ('hinf', 'ii', True)
    """
    return read_tree(path, "synth")
