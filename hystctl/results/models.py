"""Material models from result files: what ``--model`` and ``material: {from: ...}`` load.

A model reference is one of

* a named parameter set, e.g. ``terfenol-d`` (:data:`~hystctl.models.parameters.PARAMETER_SETS`);
* a ``hystctl fit`` result: its fitted homogenized energy model (group ``model``);
* a ``hystctl diagnose`` result, ``PATH`` or ``PATH#extended``: the model the diagnosis
  accepted (its base when the cause is ``none``), or ``PATH#base``: the base fit.  The
  models are rebuilt from the stored fitted values, in the diagnosis' quadrature
  (:data:`~hystctl.diagnosis.coordinates.DIAGNOSIS_QUADRATURE`), by the catalogue's own
  :func:`~hystctl.diagnosis.catalogue.static_parameters`.

Every loaded model is a static :class:`~hystctl.models.parameters.HEMParameters` (normal
or lognormal coercive density) and a :class:`~hystctl.models.extensions.DynamicLoss`
(rate dependence; zero for a static model).  What else a diagnosis can name (a sensor
delay or offset, the quartic strain law, the thermal kernel, the nonparametric density)
loads as far as its cause, and each command that cannot use it says so in one line
(:func:`check_usable`), naming the ``#base`` model it can use instead.
"""

from __future__ import annotations

import dataclasses
import math
import typing
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

from hystctl.diagnosis.catalogue import NONE, parts, static_parameters
from hystctl.diagnosis.coordinates import DIAGNOSIS_QUADRATURE
from hystctl.errors import ConfigError, DataFormatError, HystctlError, value_repr
from hystctl.experiments.physics import FittedData
from hystctl.io.config import from_mapping, load_yaml
from hystctl.io.hdf5 import ATTRS, check_version, read_result
from hystctl.io.limits import check_resources
from hystctl.models.extensions import DynamicLoss
from hystctl.models.parameters import PARAMETER_SETS, HEMParameters, parameter_set
from hystctl.results import fit as fit_result

T = TypeVar("T")

#: The parts of a diagnose result a reference may name after ``#``.
PARTS = ("extended", "base")

#: Causes that describe the B-H measurement, not the rod.
SENSOR_CAUSES = ("sensor_delay", "sensor_offset")

#: Why a command cannot use a cause, for the causes no command runs.
_UNUSABLE = {
    "sensor_delay": "a sensor delay describes the B-H measurement, not the rod",
    "sensor_offset": "a sensor offset describes the B-H measurement, not the rod",
    "quartic_magnetostriction": "the quartic strain law changes only the strain, which the "
                                "linear plant (21) does not use",
    "thermal_relaxation": "the closed loop and the inverse have no thermal kernel",
    "density_shape": "the nonparametric density's relay weights are not stored in the "
                     "diagnose result",
}


@dataclasses.dataclass(frozen=True)
class LoadedModel:
    """A material model as a command takes it, and where it came from.

    Attributes
    ----------
    params : HEMParameters
        The static homogenized energy model (14) [SI].
    dynamic_loss : DynamicLoss
        Its dynamic field (rate dependence); zero for a static model [SI].
    cause : str
        The diagnosis cause the model carries (``none``: the static model) [-].
    kind : str
        ``named``, ``fit`` or ``diagnose`` [-].
    source : str
        The reference as given (a set name, or the file with its ``#part``) [-].
    sha256 : str
        SHA-256 of the file's bytes ("" for a named set) [-].
    dropped : tuple of str
        Sensor parts of the cause left out (``drop_sensor``) [-].
    data : FittedData or None
        The range of the data the model was fitted to, and whether it had strain; None
        for a named set [-].
    """

    params: HEMParameters
    dynamic_loss: DynamicLoss
    cause: str
    kind: str
    source: str
    sha256: str
    dropped: tuple[str, ...] = ()
    data: FittedData | None = None

    def provenance(self, prefix: str = "model") -> dict[str, str]:
        """Root attributes of a result that used this model (``model_*`` by default)."""
        out = {f"{prefix}_source": self.source, f"{prefix}_sha256": self.sha256,
               f"{prefix}_kind": self.kind, f"{prefix}_cause": self.cause}
        if self.dropped:
            out[f"{prefix}_dropped"] = ",".join(self.dropped)
        return out


def split_reference(reference: str | Path) -> tuple[Path, str | None]:
    """(file, part) of ``PATH`` or ``PATH#part``."""
    text = str(reference)
    path, sep, part = text.rpartition("#")
    if not sep or not path:
        return Path(text), None
    if part not in PARTS:
        raise ConfigError(f"{text}: unknown model part {part!r}; use {path}#extended or "
                          f"{path}#base")
    return Path(path), part


def read_model(reference: str | Path, command: str, drop_sensor: bool = False) -> LoadedModel:
    """The model ``reference`` names, checked for ``command`` (:func:`check_usable`).

    Raises
    ------
    ConfigError, DataFormatError
        One line naming the reference: an unknown set or part, a missing file, a file
        of another command, a newer file version, a missing group, or a model the
        command cannot use.

    ``drop_sensor`` keeps a diagnosis whose cause includes a sensor delay or offset and
    drops those parts (they describe the B-H measurement, which the closed loop does
    not have), recording them in ``dropped``; otherwise they are refused.

    Parameters
    ----------
    reference : str or Path
        A named set (``terfenol-d``), a ``hystctl fit`` result, or a ``hystctl
        diagnose`` result (``PATH``: the accepted model, ``PATH#base``: its base fit).
    command : str
        The command that will use it (``simulate``, ``invert``, ``study``): what it
        can use is checked [-].
    drop_sensor : bool
        See above [-].

    Returns
    -------
    LoadedModel
        ``params`` (and ``dynamic_loss``) to put in a config's ``material``, and the
        provenance a result records.

    Examples
    --------
    What ``--model terfenol-d`` reads; a fit or diagnose result is read the same way:

    >>> from dataclasses import replace
    >>> from hystctl import SimulateConfig, read_model
    >>> model = read_model("terfenol-d", "simulate")
    >>> model.kind, model.params.coercive_field_mean
    ('named', 300.0)
    >>> config = replace(SimulateConfig(), material=model.params,
    ...                  dynamic_loss=model.dynamic_loss)  # as simulate --model does
    """
    path, part = split_reference(reference)
    if part is None and not path.exists() and str(path).lower() in PARAMETER_SETS:
        model = LoadedModel(parameter_set(str(path)), DynamicLoss(), NONE, "named",
                            str(path), "")
        return check_usable(model, command)
    tree = read_result(path)
    attrs = tree.get(ATTRS, {})
    _check_version(path, attrs.get("hystctl_version"))
    command_attr = str(attrs.get("command", ""))
    written_by = command_attr.split(" ")[0]
    digest = fit_result.file_digest(path)
    if written_by == "fit":
        if part is not None:
            raise ConfigError(f"{reference}: a fit result holds one model; drop '#{part}'")
        fitted = fit_result.model_from_tree(tree, path, digest)
        model = LoadedModel(fitted.params, DynamicLoss(), NONE, "fit", str(path), digest,
                            data=fitted_data(tree.get("fit_data"), ("field", "magnetization"),
                                             str(path), fitted.params))
    elif written_by == "diagnose":
        model = _diagnosis_model(tree, path, part or "extended", digest)
        model = dataclasses.replace(model, data=fitted_data(
            tree.get("data"), ("H", "M"), model.source, model.params))
        if drop_sensor:
            gone = tuple(p for p in parts(model.cause) if p in SENSOR_CAUSES)
            model = dataclasses.replace(model, dropped=gone)
    else:
        raise DataFormatError(f"{path}: not a model (written by {command_attr!r});"
                              " give a 'hystctl fit' or 'hystctl diagnose' result, or a named "
                              f"set ({', '.join(PARAMETER_SETS)})")
    return check_usable(model, command)


def fitted_data(groups: Any, keys: tuple[str, str], source: str,
                params: HEMParameters) -> FittedData | None:
    """The range of the data groups of a fit (``fit_data``: ``field``, ``magnetization``)
    or diagnose result (``data``: ``H``, ``M``), and whether any has ``strain``; None
    where the file holds no data group."""
    if not isinstance(groups, dict):
        return None
    peaks, strain = [[], []], False
    for group in groups.values():
        if not isinstance(group, dict):
            continue
        for peak, key in zip(peaks, keys, strict=True):
            values = np.abs(np.asarray(group.get(key, []), dtype=float)).ravel()
            values = values[np.isfinite(values)]
            if values.size:
                peak.append(float(values.max()))
        strain |= group.get("strain") is not None
    if not peaks[0] and not peaks[1]:
        return None
    return FittedData(source, max(peaks[0], default=math.nan),
                      max(peaks[1], default=math.nan), strain, params.magnetoelastic_coupling)


def _check_version(path: Path, version: Any) -> None:
    """A model file must say which hystctl wrote it, and not a newer one."""
    try:
        check_version(version)
    except DataFormatError as exc:
        raise DataFormatError(f"{path}: {exc}") from None


def _diagnosis_model(tree: dict, path: Path, part: str, digest: str) -> LoadedModel:
    """The base or extended model of a diagnose result."""
    source = f"{path}#{part}"
    group = tree.get(part)
    values = group.get("values", {}).get(ATTRS) if isinstance(group, dict) else None
    cause = group.get(ATTRS, {}).get("cause") if isinstance(group, dict) else None
    if not isinstance(values, dict) or not isinstance(cause, str):
        raise DataFormatError(f"{path}: no group '{part}' with its fitted values and cause; "
                              "rerun 'hystctl diagnose'")
    static_base = tree.get(ATTRS, {}).get("static_base", "parametric")
    if static_base != "parametric":
        raise ConfigError(f"{source}: its static base is the {static_base} density, whose "
                          "relay weights the diagnose result does not store; no command can "
                          "run it yet")
    try:
        values = {k: _number(v) for k, v in values.items()}
        params = static_parameters(cause, values, DIAGNOSIS_QUADRATURE)
        dynamic = DynamicLoss(values.get("time_constant", 0.0),
                              values.get("excess_coefficient", 0.0))
    except (KeyError, ValueError, TypeError, OverflowError, HystctlError) as exc:
        raise DataFormatError(f"{source}: the stored values do not make a model "
                              f"({value_repr(str(exc))}); rerun 'hystctl diagnose'") from None
    if "rate_dependence" not in parts(cause):
        dynamic = DynamicLoss()
    return LoadedModel(params, dynamic, cause, "diagnose", source, digest)


def _number(value: Any) -> float:
    """A stored parameter as a finite float; a string, array or non-finite value is not
    one (ValueError)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or \
            not math.isfinite(float(value)):
        raise ValueError(f"a parameter is {value_repr(value)}, not a finite number")
    return float(value)


def check_usable(model: LoadedModel, command: str) -> LoadedModel:
    """``model`` if ``command`` can run it; one line naming the cause and the way out."""
    base = model.source.rpartition("#")[0] or model.source
    way_out = (f"use {base}#base, the diagnosis' base model" if command != "study discrepancy"
               else "the study needs an extension the closed loop can run")
    for p in parts(model.cause):
        if p in _UNUSABLE and p not in model.dropped:
            raise ConfigError(f"{model.source}: 'hystctl {command}' cannot use the cause {p} "
                              f"({_UNUSABLE[p]}); {way_out}")
    if command == "invert" and model.dynamic_loss.active:
        raise ConfigError(f"{model.source}: 'hystctl invert' inverts the quasi-static model and "
                          "cannot use rate dependence; use it in 'hystctl simulate' or "
                          f"'study', or give {base}#base")
    return model


#: Config sections that may hold a model reference, and the dynamic-loss section each fills.
MODEL_SECTIONS = {"material": "dynamic_loss", "inverse_material": "inverse_dynamic_loss"}

#: Top-level names for the same references: ``plant_model: REF`` (or ``{from: REF}``) is
#: ``material: {from: REF}``, the model that stands for the real rod.
ALIASES = {"plant_model": "material", "inverse_model": "inverse_material"}


def config_references(mapping: dict[str, Any], source: str, command: str
                      ) -> tuple[dict[str, Any], dict[str, LoadedModel]]:
    """Resolve ``material: {from: REF}`` (and ``inverse_material``, or the top-level
    aliases :data:`ALIASES`) in a config mapping.

    Returns the mapping with each reference replaced by the model's parameters (and
    its dynamic field, zero for a static model, written into the matching section
    unless the config gives that section) and the loaded models by section.  A
    section that gives ``from`` beside other keys, or a reference whose dynamic field
    collides with an explicit dynamic-loss section, is one line.
    """
    out = _expand_aliases(mapping, source)
    loaded: dict[str, LoadedModel] = {}
    for section, dynamic_section in MODEL_SECTIONS.items():
        value = out.get(section)
        if not (isinstance(value, dict) and "from" in value):
            continue
        _check_reference(value, section, source)
        try:
            model = read_model(value["from"], command)
        except HystctlError as exc:
            raise type(exc)(f"{source}: {section}.from: {exc}") from None
        loaded[section] = model
        out[section] = dataclasses.asdict(model.params)
        if dynamic_section in out and model.dynamic_loss.active:
            raise ConfigError(f"{source}: '{dynamic_section}' is given and {section}.from "
                              "has its own rate dependence; give one of them")
        if dynamic_section not in out:  # a static reference means no dynamic field
            out[dynamic_section] = dataclasses.asdict(model.dynamic_loss)
    return out, loaded


def _expand_aliases(mapping: dict[str, Any], source: str) -> dict[str, Any]:
    """A copy of ``mapping`` with each top-level alias of :data:`ALIASES` replaced by its
    section's ``{from: REF}``; one line where both are given or the alias is no
    reference."""
    out = dict(mapping)
    for alias, section in ALIASES.items():
        if alias not in out:
            continue
        if section in out:
            raise ConfigError(f"{source}: give '{alias}' or '{section}', not both (the same "
                              "model)")
        value = out.pop(alias)
        out[section] = {"from": value} if isinstance(value, str) else value
        if not (isinstance(out[section], dict) and set(out[section]) == {"from"}):
            raise ConfigError(f"{source}: '{alias}' must be a model reference, e.g. "
                              f"{alias}: {{from: results/fit.h5}}")
    return out


def _check_reference(value: dict[str, Any], section: str, source: str) -> None:
    """One line unless the section ``value`` gives ``from`` alone, a file or set name."""
    if set(value) != {"from"}:
        extra = sorted(set(value) - {"from"})[0]
        raise ConfigError(f"{source}: '{section}' gives 'from' and '{extra}'; give either "
                          "a model reference or the parameters")
    if not isinstance(value["from"], str):
        raise ConfigError(f"{source}: {section}.from must be a file or a set name, e.g. "
                          "results/fit.h5 or terfenol-d")


def load_config_with_models(cls: type[T], path: str | Path | None, command: str
                            ) -> tuple[T, dict[str, LoadedModel]]:
    """:func:`hystctl.io.config.load_config` with the model references resolved.

    Where ``cls`` takes the material as parameters (``SimulateConfig``), the
    referenced model's parameters and dynamic field go into the config, so the
    result stores the model it ran.  Where it takes a set name (``InvertConfig``),
    the section is removed and the caller applies the returned model.
    """
    if path is None:
        return cls(), {}
    mapping, loaded = config_references(load_yaml(path), str(path), command)
    hints = typing.get_type_hints(cls)
    for section in loaded:
        if hints.get(section) is str:
            mapping.pop(section)
    config = from_mapping(cls, mapping, source=str(path))
    check_resources(config, str(path))
    return config, loaded
