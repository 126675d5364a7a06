"""YAML configuration: each section maps to one frozen dataclass.

:func:`load_config` reads a YAML file and builds a dataclass tree, rejecting
unknown keys and wrong types by name.  Physical validation lives in each
dataclass's ``__post_init__``; its :class:`~hystctl.errors.ConfigError` is
re-raised here with the file and key prepended, so every message names the
file, the key and the fix.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import types
import typing
from pathlib import Path
from typing import Any, TypeVar

import yaml

from hystctl.errors import ConfigError, value_repr
from hystctl.io.files import read_text_file
from hystctl.io.limits import CONFIG_MAX_BYTES, check_resources

T = TypeVar("T")


#: Deepest nesting of a YAML document [levels] (the shipped configs use 4).
MAX_DEPTH = 64

#: Most nodes a YAML document may hold once its aliases are expanded [-]; a scalar
#: counts one node per 100 characters, so expanded text stays under about 10 MB.
MAX_NODES = 100_000

#: Largest magnitude of a number in a config [SI units]: far above any physical value
#: here (the largest shipped is 8e8), and low enough that squares and sums over many
#: samples stay finite.
MAX_MAGNITUDE = 1e30


class _BoundedLoader(yaml.SafeLoader):
    """``yaml.SafeLoader`` that refuses deep nesting, recursive aliases and alias
    expansions (a "billion laughs" document) beyond :data:`MAX_NODES` nodes."""

    def __init__(self, stream: str) -> None:
        super().__init__(stream)
        self._depth = 0

    def compose_node(self, parent: Any, index: Any) -> Any:
        self._depth += 1
        try:
            if self._depth > MAX_DEPTH:
                raise yaml.YAMLError(f"line {self.peek_event().start_mark.line + 1}: nesting "
                                     f"deeper than {MAX_DEPTH} levels")
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1

    def construct_mapping(self, node: Any, deep: bool = False) -> Any:
        """A mapping, refusing a key given twice (YAML keeps the last in silence)."""
        if isinstance(node, yaml.MappingNode):
            seen: dict[Any, int] = {}
            for key_node, _ in node.value:
                if key_node.tag == "tag:yaml.org,2002:merge" or \
                        not isinstance(key_node, yaml.ScalarNode):
                    continue
                key = self.construct_object(key_node)
                if key in seen:
                    raise yaml.constructor.ConstructorError(
                        None, None, f"key {value_repr(key)} given twice (first on line "
                        f"{seen[key] + 1}); keep one", key_node.start_mark)
                seen[key] = key_node.start_mark.line
        return super().construct_mapping(node, deep)

    def get_single_node(self) -> Any:
        node = super().get_single_node()
        if node is not None:
            _expanded_size(node, {}, set())
        return node


def _expanded_size(node: Any, sizes: dict[int, int], active: set[int]) -> int:
    """Nodes under ``node`` with aliases expanded, long scalars counted by length
    (memoized: linear in the document)."""
    key = id(node)
    if key in sizes:
        return sizes[key]
    if key in active:
        raise yaml.YAMLError(f"line {node.start_mark.line + 1}: recursive alias")
    active.add(key)
    size = 1 + (len(node.value) // 100 if isinstance(node, yaml.ScalarNode) else 0)
    if isinstance(node, yaml.SequenceNode):
        size += sum(_expanded_size(v, sizes, active) for v in node.value)
    elif isinstance(node, yaml.MappingNode):
        size += sum(_expanded_size(k, sizes, active) + _expanded_size(v, sizes, active)
                    for k, v in node.value)
    active.discard(key)
    if size > MAX_NODES:
        raise yaml.YAMLError(f"line {node.start_mark.line + 1}: aliases expand to more than "
                             f"{MAX_NODES} values (an alias bomb?); write the values out")
    sizes[key] = size
    return size


def _parse_yaml(text: str, path: Path) -> Any:
    loader = None
    try:
        loader = _BoundedLoader(text)  # its reader refuses control characters at once
        return loader.get_single_data()
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark
        where = f" line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = exc.problem or "invalid YAML"
        raise ConfigError(f"{path}:{where}: malformed YAML ({problem}); fix the syntax") from None
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path}: malformed YAML ({exc}); fix the file") from None
    except RecursionError:
        raise ConfigError(f"{path}: YAML nested too deeply; flatten the file") from None
    except (ValueError, TypeError, OverflowError) as exc:
        # a scalar PyYAML cannot build (a date such as 2024-13-01, a 5000-digit integer)
        raise ConfigError(f"{path}: a value cannot be read ({value_repr(str(exc))}); fix "
                          "it") from None
    finally:
        if loader is not None:
            loader.dispose()


def load_yaml(path: str | Path) -> dict[str, Any]:
    """Read a YAML mapping; one-line errors for a missing, binary or malformed file.

    The file must be UTF-8 text (:func:`hystctl.io.files.read_text_file`); the YAML is
    parsed by a bounded safe loader (no deep nesting, no alias explosion).
    """
    path = Path(path)
    text = read_text_file(path, "config file", ConfigError, CONFIG_MAX_BYTES)
    data = _parse_yaml(text, path)
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ConfigError(
            f"{path}: top level must be a mapping of sections, got {type(data).__name__}"
        )
    return data


def load_config(cls: type[T], path: str | Path | None) -> T:
    """Build ``cls`` from the YAML file at ``path``; defaults when ``path`` is None.

    Parameters
    ----------
    cls : type
        A command's config dataclass (:class:`~hystctl.experiments.simulate.SimulateConfig`,
        ...): one YAML section per field, in SI units.
    path : str, Path or None
        The YAML file; keys it leaves out keep their defaults.

    Returns
    -------
    cls
        The config, checked against the bounds on work and memory.

    Raises
    ------
    ConfigError
        One line naming the file and the key: an unknown key, a wrong type, an
        unphysical value, or more work or memory than the bounds allow.

    Examples
    --------
    >>> import pathlib, tempfile
    >>> from hystctl import SimulateConfig, load_config
    >>> path = pathlib.Path(tempfile.mkdtemp()) / "simulate.yaml"
    >>> _ = path.write_text("loop: {inverse: exact}")
    >>> config = load_config(SimulateConfig, path)
    >>> config.loop.inverse, config.loop.control_rate  # the key given, a default
    ('exact', 20000.0)
    >>> _ = path.write_text("loop: {control_rat: 1000}")
    >>> load_config(SimulateConfig, path)  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    hystctl.errors.ConfigError: ...simulate.yaml: unknown key 'loop.control_rat'; ...
    """
    if path is None:
        return cls()
    config = from_mapping(cls, load_yaml(path), source=str(path))
    check_resources(config, str(path))
    return config


def from_mapping(cls: type[T], mapping: Any, source: str = "<config>", prefix: str = "") -> T:
    """Recursively build dataclass ``cls`` from a mapping, checking keys and types."""
    where = prefix.rstrip(".") or "top level"
    if not isinstance(mapping, dict):
        raise ConfigError(
            f"{source}: section '{where}' must be a mapping, got {type(mapping).__name__}"
        )
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls) if f.init}
    for key in mapping:
        if key not in names:
            raise ConfigError(
                f"{source}: unknown key '{prefix}{key}'; valid keys in '{where}' are: "
                f"{', '.join(sorted(names))}"
            )
    kwargs = {}
    for key, value in mapping.items():
        kwargs[key] = _coerce(hints[key], value, source, f"{prefix}{key}")
    try:
        return cls(**kwargs)
    except ConfigError as exc:
        raise ConfigError(f"{source}: in '{where}': {exc}") from None
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{source}: in '{where}': {exc}") from None


def _coerce(tp: Any, value: Any, source: str, key: str) -> Any:
    """``value`` of config key ``key`` as type ``tp``; one ConfigError line if it is not one."""
    origin = typing.get_origin(tp)
    if dataclasses.is_dataclass(tp):
        return from_mapping(tp, value, source, prefix=key + ".")
    if origin in (typing.Union, types.UnionType):
        return _coerce_union(typing.get_args(tp), value, source, key)
    if origin is typing.Literal:
        args = typing.get_args(tp)
        if value not in args:
            raise ConfigError(
                f"{source}: key '{key}' = {value_repr(value)}; use one of "
                f"{', '.join(map(repr, args))}"
            )
        return value
    if origin in (tuple, list):
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{source}: key '{key}' must be a list, got {value_repr(value)}")
        args = typing.get_args(tp)
        inner = args[0] if args else Any
        items = [_coerce(inner, v, source, f"{key}[{i}]") for i, v in enumerate(value)]
        return tuple(items) if origin is tuple else items
    if origin is dict:
        if not isinstance(value, dict):
            raise ConfigError(f"{source}: key '{key}' must be a mapping, got {value_repr(value)}")
        return dict(value)
    scalar = _SCALARS.get(tp)
    return value if scalar is None else scalar(value, source, key)


def _coerce_union(args: tuple, value: Any, source: str, key: str) -> Any:
    """The first member type of a union (``X | None``) that takes ``value``."""
    if value is None and type(None) in args:
        return None
    errors = []
    for arg in args:
        if arg is type(None):
            continue
        try:
            return _coerce(arg, value, source, key)
        except ConfigError as exc:
            errors.append(str(exc))
    raise ConfigError(errors[0] if errors else f"{source}: key '{key}' has a bad value")


def _coerce_float(value: Any, source: str, key: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        value = _parse_float(value, source, key)
    try:
        value = float(value)
    except OverflowError:
        value = math.inf
    if math.isnan(value):
        raise ConfigError(f"{source}: key '{key}' is NaN; give a number")
    if abs(value) > MAX_MAGNITUDE:
        raise ConfigError(f"{source}: key '{key}' = {value:g} is out of range; give a "
                          f"number of magnitude at most {MAX_MAGNITUDE:g} (SI units)")
    return value


def _coerce_int(value: Any, source: str, key: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        if isinstance(value, float) and value.is_integer() and abs(value) <= MAX_MAGNITUDE:
            return int(value)
        raise ConfigError(f"{source}: key '{key}' must be an integer, got {value_repr(value)}")
    if abs(value) > MAX_MAGNITUDE:
        raise ConfigError(f"{source}: key '{key}' = {value_repr(value)} is out of range; "
                          f"give an integer of magnitude at most {MAX_MAGNITUDE:g}")
    return value


def _coerce_bool(value: Any, source: str, key: str) -> bool:
    if not isinstance(value, bool):
        raise ConfigError(
            f"{source}: key '{key}' must be true or false, got {value_repr(value)}")
    return value


def _coerce_str(value: Any, source: str, key: str) -> str:
    if not isinstance(value, str):
        raise ConfigError(f"{source}: key '{key}' must be a string, got {value_repr(value)}")
    return value


#: The scalar field types and their checks; any other annotation passes the value through.
_SCALARS = {float: _coerce_float, int: _coerce_int, bool: _coerce_bool, str: _coerce_str}


def _parse_float(value: Any, source: str, key: str) -> float:
    # YAML 1.1 reads "1e8" (no dot) as a string; accept it as a number.
    if isinstance(value, str):
        try:
            return float(value)
        except ValueError:
            pass
    raise ConfigError(f"{source}: key '{key}' must be a number, got {value_repr(value)}")


def to_mapping(obj: Any) -> Any:
    """A dataclass tree as plain YAML/JSON-able data (tuples become lists)."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: to_mapping(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, (list, tuple)):
        return [to_mapping(v) for v in obj]
    if isinstance(obj, dict):
        return {k: to_mapping(v) for k, v in obj.items()}
    return obj


def dump_yaml(obj: Any) -> str:
    """YAML text of a dataclass tree, loadable by :func:`load_config`."""
    return yaml.safe_dump(to_mapping(obj), sort_keys=False)


def config_hash(obj: Any) -> str:
    """SHA-256 of the canonical JSON of a config (dataclass tree or mapping)."""
    text = json.dumps(to_mapping(obj), sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode()).hexdigest()
