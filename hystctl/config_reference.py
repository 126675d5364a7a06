"""Generate the config reference (docs/config.md) from the config dataclasses.

Every ``hystctl`` command reads one YAML file whose sections map to frozen
dataclasses (:mod:`hystctl.io.config`).  This module walks each command's
config class, reads the numpydoc ``Attributes`` section of every dataclass it
reaches (following base classes for fields a subclass does not document) and
writes one Markdown table per section: key, type, default, unit, meaning.  The
unit is the last bracketed token without a comma in a field's description
(``[A/m]``, ``[-]``, ``[1]``); ``[0, 1)`` style intervals are not units.

``python -m hystctl.config_reference > docs/config.md`` (``make docs``)
regenerates the page; ``tests/test_config_reference.py`` fails when the page is
stale or when a field has no unit.
"""

from __future__ import annotations

import ast
import dataclasses
import inspect
import re
import sys
import types
import typing
from collections.abc import Iterator
from typing import Any

from hystctl.experiments.diagnose import DiagnoseConfig
from hystctl.experiments.fit import FitConfig
from hystctl.experiments.invert import InvertConfig
from hystctl.experiments.simulate import SimulateConfig
from hystctl.experiments.study import StudyConfig
from hystctl.experiments.synth import SynthConfig
from hystctl.io import limits

#: (commands, config class, shipped config) for every command that reads a config.
COMMANDS: tuple[tuple[str, type, str], ...] = (
    ("hystctl fit", FitConfig, "configs/fit.yaml"),
    ("hystctl invert", InvertConfig, "configs/invert.yaml"),
    ("hystctl synth", SynthConfig, "configs/synth.yaml"),
    ("hystctl simulate", SimulateConfig, "configs/simulate.yaml"),
    ("hystctl study", StudyConfig, "configs/study.yaml"),
    ("hystctl diagnose, hystctl diagnose-synth", DiagnoseConfig, "configs/diagnose.yaml"),
)

_ENTRY = re.compile(r"^(\w+(?:\s*,\s*\w+)*)\s*:\s*(.*)$")
_BRACKET = re.compile(r"\[([^\[\]]*)\]")


@dataclasses.dataclass(frozen=True)
class Row:
    """One leaf key of a config section."""

    key: str
    type: str
    default: str
    unit: str | None
    meaning: str
    owner: str


def attributes(cls: type) -> dict[str, tuple[str, str]]:
    """``{field: (type text, description)}`` from the numpydoc Attributes section.

    Entries of base classes fill in fields the class itself does not document.
    """
    out: dict[str, tuple[str, str]] = {}
    for klass in reversed(cls.__mro__):
        if klass is object or "__doc__" not in vars(klass) or not vars(klass)["__doc__"]:
            continue
        out.update(_parse_attributes(inspect.cleandoc(vars(klass)["__doc__"])))
    return out


def _parse_attributes(doc: str) -> dict[str, tuple[str, str]]:
    lines = doc.splitlines()
    try:
        start = lines.index("Attributes") + 2
    except ValueError:
        return {}
    out: dict[str, tuple[str, str]] = {}
    names: list[str] = []
    for line in lines[start:]:
        if line and not line[0].isspace():
            match = _ENTRY.match(line)
            if not match:
                break
            names = [n.strip() for n in match.group(1).split(",")]
            for name in names:
                out[name] = (match.group(2).strip(), "")
        elif line.strip() and names:
            for name in names:
                kind, text = out[name]
                out[name] = (kind, f"{text} {line.strip()}".strip())
    return out


def unit_of(description: str) -> str | None:
    """The unit: the last bracketed token without a comma, or None."""
    units = [u for u in _BRACKET.findall(description) if "," not in u]
    return units[-1].strip() if units else None


def _meaning(description: str, unit: str | None) -> str:
    text = re.sub(r":math:`([^`]*)`", r"`\1`", description)
    text = re.sub(r":\w+:`~(?:[\w.]*\.)?([^`]+)`", r"`\1`", text)  # ~a.b.c shows c
    text = re.sub(r":\w+:`([^`]+)`", r"`\1`", text).replace("``", "`")
    if unit is not None:
        token = f"[{unit}]"
        cut = text.rfind(token)
        text = (text[:cut].rstrip() + text[cut + len(token):]).strip()
        text = re.sub(r"\s+([.;,)])", r"\1", text)
    return text.replace("|", "\\|")


def _section_class(tp: Any) -> type | None:
    """The dataclass a field's type names (also inside ``X | None``), else None."""
    if dataclasses.is_dataclass(tp):
        return tp
    if typing.get_origin(tp) in (typing.Union, types.UnionType):
        inner = [a for a in typing.get_args(tp) if a is not type(None)]
        if len(inner) == 1 and dataclasses.is_dataclass(inner[0]):
            return inner[0]
    return None


def type_name(tp: Any) -> str:
    """Readable YAML-side type: ``float``, ``list of str``, ``float or null`` ..."""
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if origin in (typing.Union, types.UnionType):
        parts = [type_name(a) for a in args if a is not type(None)]
        return " or ".join(parts) + (" or null" if type(None) in args else "")
    if origin is typing.Literal:
        return "one of " + ", ".join(repr(a) for a in args)
    if origin in (tuple, list):
        return f"list of {type_name(args[0])}" if args else "list"
    if origin is dict or tp is dict:
        return "mapping"
    if dataclasses.is_dataclass(tp):
        return f"section ({tp.__name__})"
    return getattr(tp, "__name__", str(tp))


def yaml_value(value: Any) -> str:
    """A default written as it would be in YAML."""
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return _float(value)
    if isinstance(value, (tuple, list)):
        return "[" + ", ".join(yaml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{k}: {yaml_value(v)}" for k, v in value.items()) + "}"
    if dataclasses.is_dataclass(value):
        return type(value).__name__
    return str(value)


def _float(value: float) -> str:
    """Shortest round-tripping form, exponent written as in the configs (1.0e8)."""
    for digits in range(6, 18):
        text = format(value, f".{digits}g")
        if float(text) == value:
            break
    if "e" in text:
        mantissa, exponent = text.split("e")
        return f"{mantissa if '.' in mantissa else mantissa + '.0'}e{int(exponent)}"
    return text if "." in text or "n" in text else text + ".0"


def _class_default(f: dataclasses.Field) -> Any:
    if f.default is not dataclasses.MISSING:
        return f.default
    if f.default_factory is not dataclasses.MISSING:
        return f.default_factory()
    return dataclasses.MISSING


def _default_text(f: dataclasses.Field, instance: Any) -> str:
    """Default when the section is omitted; the class's own too when a partial
    section would give a different value (a YAML section starts from its class)."""
    value = getattr(instance, f.name)
    own = _class_default(f)
    text = f"`{yaml_value(value)}`"
    if own is not dataclasses.MISSING and own != value:
        text += f" (`{yaml_value(own)}` in a partial section)"
    return text


def sections(cls: type, instance: Any = None, path: str = "", description: str = ""
             ) -> Iterator[tuple[str, type, list[Row], str]]:
    """``(dotted path, class, leaf rows, section description)``, depth first."""
    instance = cls() if instance is None else instance
    hints = typing.get_type_hints(cls)
    docs = attributes(cls)
    rows: list[Row] = []
    children: list[tuple[str, type, Any, str]] = []
    for f in dataclasses.fields(cls):
        if not f.init:
            continue
        text = docs.get(f.name, ("", ""))[1]
        sub = _section_class(hints[f.name])
        if sub is not None:
            value = getattr(instance, f.name)
            note = "" if value is not None else (
                f" Optional: `null` by default; give the keys of `{sub.__name__}` to set it.")
            children.append((f.name, sub, value, (_meaning(text, unit_of(text)) + note).strip()))
            continue
        unit = unit_of(text)
        rows.append(Row(f.name, type_name(hints[f.name]), _default_text(f, instance), unit,
                        _meaning(text, unit), cls.__name__))
    yield path, cls, rows, description
    for name, sub, value, text in children:
        yield from sections(sub, sub() if value is None else value,
                            f"{path}.{name}" if path else name, text)


def key_unit(cls: type, key: str) -> str | None:
    """The [unit] a config class's docstrings give the dotted ``key`` (``loop.bias_field``
    -> ``A/m``), or None for a key they do not document."""
    section, _, leaf = key.rpartition(".")
    for path, _, rows, _ in sections(cls):
        if path == section:
            return next((r.unit for r in rows if r.key == leaf), None)
    return None


def missing_units(configs: tuple[type, ...] | None = None) -> list[str]:
    """``Class.field`` of every config field whose docstring gives no [unit]."""
    configs = tuple(cls for _, cls, _ in COMMANDS) if configs is None else configs
    bad = {
        f"{row.owner}.{row.key}"
        for cls in configs
        for _, _, rows, _ in sections(cls)
        for row in rows
        if not row.unit
    }
    return sorted(bad)


def _summary(cls: type) -> str:
    doc = inspect.getdoc(cls) or ""
    return _meaning(" ".join(doc.split("\n\n")[0].split()), None)


def _table(rows: list[Row]) -> list[str]:
    out = ["| key | type | default | unit | meaning |", "| --- | --- | --- | --- | --- |"]
    for r in rows:
        unit = f"`{r.unit}`" if r.unit else "**missing**"
        out.append(f"| `{r.key}` | {r.type} | {r.default} | {unit} | {r.meaning} |")
    return out


HEADER = """\
# Config reference

<!-- Generated by `python -m hystctl.config_reference > docs/config.md` (`make docs`)
from the config dataclasses' docstrings.  Do not edit by hand:
tests/test_config_reference.py fails when this page is stale. -->

Every command that takes a `CONFIG` reads one YAML file.  Each top-level key is a
section, and each section maps to one frozen dataclass (named after the section
below); nested sections are written as nested mappings (`weights.sensor_tone` is
`weights:` then `sensor_tone:`).  Values are in SI units; the unit column gives
each key's unit (`-`: a count, a name or a flag; `1`: a dimensionless ratio).
Unknown keys, wrong types and unphysical values are refused with one line naming
the file, the key and the fix (exit code 2).  A key left out keeps its default;
a section left out keeps the command's default for that section, and a section
given in part starts from its class's own defaults (where the two differ, the
table shows both).  The committed `configs/*.yaml` are the configs `make all` and
`make studies` run, with a comment on every choice; the built-in defaults equal them
but for the keys `tests/test_defaults.py` names.
"""


def render() -> str:
    """The whole docs/config.md page."""
    lines = [HEADER]
    for command, cls, shipped in COMMANDS:
        lines += [f"## `{command}`", "",
                  f"{_summary(cls)}  Class `{cls.__module__}.{cls.__name__}`; the shipped "
                  f"config is `{shipped}`.", ""]
        for path, klass, rows, description in sections(cls):
            if not rows:
                if path:
                    lines += [f"### `{path}` ({klass.__name__})", "",
                              description or _summary(klass), "",
                              "Sub-sections only (below).", ""]
                continue
            title = f"### `{path}` ({klass.__name__})" if path else "### top-level keys"
            intro = [description or _summary(klass), ""] if path else []
            lines += [title, "", *intro, *_table(rows), ""]
    lines += bounds_section()
    return "\n".join(lines).rstrip() + "\n"


BOUNDS_INTRO = """\
## Bounds on work and memory

After its keys and values, every config goes through the resource guard
(`hystctl.io.limits.check_resources`) before any numerics: each estimate below is
refused past its bound with one line naming the keys, the estimate, the bound and the
fix (exit code 2).  Keys are relative to any section: `max_nfev` is both
`fit.max_nfev` and `diagnose.max_nfev`.  A list counts its entries.  The memory limit
is `HYSTCTL_MAX_MEMORY` (bytes, or a number with a K, M, G or T suffix, powers of
1024; e.g. `8G`), 4 GiB when unset.  `hystctl sweep` holds `--seeds` x the `--vary`
product to `MAX_BATCH_RUNS` (`check_batch_runs`).
"""


def constants(module: Any = limits) -> list[tuple[str, Any, str]]:
    """``(name, value, docstring)`` of every upper-case module constant with a docstring
    (a string statement right after its assignment), in source order."""
    tree = ast.parse(inspect.getsource(module))
    out = []
    for node, after in zip(tree.body, tree.body[1:], strict=False):
        if not (isinstance(node, ast.Assign) and len(node.targets) == 1
                and isinstance(node.targets[0], ast.Name)):
            continue
        name = node.targets[0].id
        if not name.isupper() or not (isinstance(after, ast.Expr)
                                      and isinstance(after.value, ast.Constant)
                                      and isinstance(after.value.value, str)):
            continue
        out.append((name, getattr(module, name), " ".join(after.value.value.split())))
    return out


def _value(value: Any) -> str:
    if isinstance(value, str):
        return f"`{value}`"
    if isinstance(value, int) and not isinstance(value, bool):
        return f"{value:,}"
    return yaml_value(value)


def _rule_row(rule: limits.Rule) -> str:
    keys = limits.named_keys("", rule.keys).replace(" x ", "` x `").replace(" / ", "` / `")
    notes = []
    if rule.factor != 1.0:
        notes.append(f"x {rule.factor:g}")
    if rule.needs:
        notes.append(f"where {', '.join(f'`{k}`' for k in rule.needs)} "
                     f"{'is' if len(rule.needs) == 1 else 'are'} set")
    if rule.when:
        notes.append(f"when `{rule.when}`")
    if rule.times[0]:
        notes.append(f"x {rule.times[1]:g} when `{rule.times[0]}`")
    what = rule.what + (f" ({', '.join(notes)})" if notes else "")
    bound = (f"memory limit, {rule.each} bytes each" if rule.bound == limits.MEMORY
             else f"`{rule.bound}` = {_value(getattr(limits, rule.bound))}")
    return f"| `{keys}` | {what} | {bound} |"


def _step_row(rule: limits.StepRule) -> str:
    model = " or ".join(f"`{k}`" for k in rule.materials) or "the default Terfenol-D set"
    about = "".join(f" + abs(`{k}`)" for k in rule.fields)
    return (f"| `{rule.step}` | Algorithm 1 steps: 2 x (largest switching field of "
            f"{model}{about}) / step | `MAX_INVERSE_STEPS` = "
            f"{_value(limits.MAX_INVERSE_STEPS)} |")


def bounds_section() -> list[str]:
    """The page's last section: every bound of :mod:`hystctl.io.limits` and what it bounds."""
    lines = [BOUNDS_INTRO, "### Estimates", "",
             "| keys | counts | bound |", "| --- | --- | --- |"]
    lines += [_rule_row(rule) for rule in limits.RULES]
    lines += [_step_row(rule) for rule in limits.STEP_RULES]
    lines += [f"| every list or mapping | entries | `MAX_LIST_ITEMS` = "
              f"{_value(limits.MAX_LIST_ITEMS)} |", "", "### Bounds", "",
              "| constant | value | unit | meaning and why |", "| --- | --- | --- | --- |"]
    for name, value, doc in constants():
        if name == "MEMORY":
            continue
        unit = unit_of(doc)
        lines.append(f"| `{name}` | {_value(value)} | `{unit or '-'}` | "
                     f"{_meaning(doc, unit)} |")
    return lines + [""]


def main() -> None:
    """Write the reference to stdout."""
    sys.stdout.write(render())


if __name__ == "__main__":
    main()
