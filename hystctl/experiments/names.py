"""The names commands take, importable without the numerics (every ``--help`` reads them)."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import PurePath
from typing import Any

#: The studies of ``hystctl study`` (:mod:`hystctl.experiments.study`).
STUDIES = ("milling-50hz", "mismatch", "delta-h", "bias", "stroke", "scale-factor",
           "discrepancy", "round-trip", "robust")


# -- what makes a run differ from the paper's, in its default output name ---------------
#: The paper's controller structure: K sees only e = r - y.
PAPER_STRUCTURE = "1dof"


def structure_tag(structure: str, repetitive: bool = False) -> str:
    """The name of a controller structure: ``feedforward``, ``2dof``, ``2dof-repetitive``
    (a plug-in repetitive part on it), ``repetitive`` (on the paper's 1-DOF loop), and
    ``""`` for the paper's ``1dof`` without one."""
    base = "" if structure == PAPER_STRUCTURE else structure
    if repetitive:
        return f"{base}-repetitive" if base else "repetitive"
    return base


def model_tag(source: str) -> str:
    """The part of a file name that names a model reference.

    A file's stem (``results/rod-fit.h5`` -> ``rod-fit``); a diagnose result, always
    ``diagnose.h5`` in its own folder, by that folder (``results/diagnose-mnzn/diagnose.h5``
    -> ``diagnose-mnzn``), with ``-base`` for its base model; a named set by its name.
    Characters other than letters, digits, ``.``, ``_`` and ``-`` become ``-``.
    """
    path, sep, part = str(source).rpartition("#")
    if not sep:
        path, part = str(source), ""
    file = PurePath(path)
    stem = file.stem if file.suffix in (".h5", ".hdf5") else file.name
    if stem == "diagnose" and file.parent.name not in ("", "."):
        stem = file.parent.name
    if part == "base":
        stem += "-base"
    return "".join(c if c.isalnum() or c in "._-" else "-" for c in stem) or "model"


def run_tag(provenance: Mapping[str, Any], structure: str = PAPER_STRUCTURE,
            repetitive: bool = False) -> str:
    """``""`` for a run of the paper's model and structure, else ``-`` and what makes it
    differ: the structure (:func:`structure_tag`), the rod's model (:func:`model_tag` of
    the ``model_source`` provenance) and, where it is another one, the inverse's
    (``inv-`` and its tag), e.g. ``-2dof-repetitive``, ``-rod-fit``, ``-rod-fit-inv-fit``.
    """
    parts = [structure_tag(structure, repetitive)]
    rod, inverse = provenance.get("model_source"), provenance.get("inverse_model_source")
    if rod:
        parts.append(model_tag(str(rod)))
    if inverse and inverse != rod:
        parts.append(f"inv-{model_tag(str(inverse))}")
    return "".join(f"-{p}" for p in parts if p)
