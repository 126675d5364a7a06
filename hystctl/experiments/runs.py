"""What each simulation in a results folder is, read from its own provenance.

A ``hystctl simulate`` result stores its config (the rod's and the inverse's material,
the reference), the model files it used (``model_source``, ``inverse_model_source``),
its controller's structure and W_d design, its case and controller kind.
:func:`run_label` names the run from these alone, whatever the file is called, and
:attr:`RunLabel.paper` says whether it is one of the paper's Section 4 runs: the
paper's Terfenol-D set as rod and inverse (no model file, no dynamic field), the
1-DOF structure and the case's own design.  The report groups every other run by its
model and structure and names its model file.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from pathlib import PurePath
from typing import Any

from hystctl.experiments.names import PAPER_STRUCTURE
from hystctl.experiments.simulate import DESIGN_FOR_CASE
from hystctl.models.parameters import TERFENOL_D
from hystctl.names import DESIGNS

#: How the report names the paper's material model.
PAPER_MODEL = "the paper's Terfenol-D set (Section 2.1)"

#: The paper's stroke frequency (Figure 1b: a 1 Hz sine) [Hz].
PAPER_STROKE_HZ = 1.0


@dataclass(frozen=True)
class RunLabel:
    """One simulation, as its provenance describes it.

    Attributes
    ----------
    path : str
        The result file, relative to the results folder [-].
    case, kind, design, structure : str
        ``case-ii``; ``h2``; the W_d design ``ii`` / ``iii``; ``1dof``,
        ``feedforward``, ``2dof``, with ``-repetitive`` for a repetitive part [-].
    model : str
        The rod's model: a model file (its reference, in backticks), the paper's set
        (:data:`PAPER_MODEL`) or the config's own material [-].
    inverse : str
        The inverse filter's model where it is not the rod's ("" otherwise) [-].
    stroke_hz : float
        Stroke frequency of the reference [Hz].
    paper_model : bool
        Rod and inverse are the paper's set, without a dynamic field [-].
    """

    path: str
    case: str
    kind: str
    design: str
    structure: str
    model: str
    inverse: str
    stroke_hz: float
    paper_model: bool

    @property
    def paper(self) -> bool:
        """One of the paper's six runs (any stroke: the row says when it is not 1 Hz)."""
        return (self.paper_model and self.structure == PAPER_STRUCTURE
                and self.design == DESIGN_FOR_CASE.get(self.case))

    @property
    def group(self) -> tuple[str, str, str]:
        """What the report groups by: the model, the inverse's, the structure."""
        return (self.model, self.inverse, self.structure)

    @property
    def models(self) -> str:
        """The model cell: the rod's model and, where another, the inverse's."""
        return self.model + (f"; inverse {self.inverse}" if self.inverse else "")

    @property
    def setup(self) -> str:
        """What the run is, in a few words: case, controller, structure, design, stroke."""
        kind = {"h2": "H2", "hinf": "H-infinity"}.get(self.kind, self.kind)
        extra = [] if self.structure == PAPER_STRUCTURE else [self.structure.replace(
            "-repetitive", " + repetitive")]
        if self.design != DESIGN_FOR_CASE.get(self.case):
            extra.append(f"case {self.design} design")
        if math.isfinite(self.stroke_hz) and self.stroke_hz != PAPER_STROKE_HZ:
            extra.append(f"{self.stroke_hz:g} Hz stroke")
        return ", ".join([self.case.replace("-", " "), kind, *extra])


def _same_material(stored: Any, reference: dict[str, Any]) -> bool:
    """A stored material mapping equal to ``reference`` (numbers to round-off)."""
    if not isinstance(stored, dict):
        return False
    for key, value in reference.items():
        got = stored.get(key)
        if isinstance(value, float):
            if not (isinstance(got, (int, float)) and math.isclose(got, value, rel_tol=1e-9)):
                return False
        elif got != value:
            return False
    return True


def _no_dynamics(section: Any) -> bool:
    return section is None or (isinstance(section, dict) and not any(
        isinstance(v, (int, float)) and v != 0 for v in section.values()))


def _design(attrs: dict[str, Any], path: str, case: str) -> str:
    """The stored design; in files written before it, from the Makefile's name
    (``...-ii-design.h5``) or the case's own."""
    design = attrs.get("design")
    if design in DESIGNS:
        return str(design)
    stem = PurePath(path).stem
    for d in ("iii", "ii"):
        if stem.endswith(f"-{d}-design"):
            return d
    return DESIGN_FOR_CASE.get(case, "?")


def model_name(source: Any, stored: Any, paper: dict[str, Any]) -> str:
    """The name of a model: its file reference, the paper's set, or the config's own."""
    if source:
        return f"`{source}`"
    return PAPER_MODEL if _same_material(stored, paper) else "the config's own material"


def run_label(path: str, attrs: dict[str, Any], config: dict[str, Any],
              structure: str) -> RunLabel:
    """The :class:`RunLabel` of a simulate result: its root ``attrs``, stored ``config``
    and controller ``structure`` (as :func:`hystctl.results.simulate.read` gives)."""
    paper = asdict(TERFENOL_D)
    case, kind = str(attrs.get("case", "?")), str(attrs.get("controller_kind", "?"))
    material = config.get("material")
    inverse_material = config.get("inverse_material")
    rod = model_name(attrs.get("model_source"), material, paper)
    inverse_source = attrs.get("inverse_model_source")
    if inverse_source and inverse_source != attrs.get("model_source"):
        inverse = f"`{inverse_source}`"
    elif inverse_material is not None and not _same_material(inverse_material, material or {}):
        inverse = model_name(None, inverse_material, paper)
    else:
        inverse = ""
    paper_model = (not attrs.get("model_source") and not inverse_source
                   and _same_material(material, paper) and not inverse
                   and _no_dynamics(config.get("dynamic_loss"))
                   and _no_dynamics(config.get("inverse_dynamic_loss")))
    stroke = (config.get("reference") or {}).get("stroke_frequency", math.nan)
    return RunLabel(path, case, kind, _design(attrs, path, case), structure, rod, inverse,
                    float(stroke) if isinstance(stroke, (int, float)) else math.nan,
                    paper_model)
