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

from hystctl.errors import ConfigError

T = TypeVar("T")


def load_yaml(path: str | Path) -> dict[str, Any]:
    """Read a YAML mapping; one-line errors for a missing or malformed file."""
    path = Path(path)
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise ConfigError(f"{path}: config file not found; check the path") from None
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read config ({exc.strerror})") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = getattr(exc, "problem", None) or "invalid YAML"
        raise ConfigError(f"{path}:{where}: malformed YAML ({problem}); fix the syntax") from None
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ConfigError(
            f"{path}: top level must be a mapping of sections, got {type(data).__name__}"
        )
    return data


def load_config(cls: type[T], path: str | Path | None) -> T:
    """Build ``cls`` from the YAML file at ``path``; defaults when ``path`` is None."""
    if path is None:
        return cls()
    return from_mapping(cls, load_yaml(path), source=str(path))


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


def _type_name(tp: Any) -> str:
    return getattr(tp, "__name__", str(tp))


def _coerce(tp: Any, value: Any, source: str, key: str) -> Any:
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if dataclasses.is_dataclass(tp):
        return from_mapping(tp, value, source, prefix=key + ".")
    if origin in (typing.Union, types.UnionType):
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
    if origin is typing.Literal:
        if value not in args:
            raise ConfigError(
                f"{source}: key '{key}' = {value!r}; use one of {', '.join(map(repr, args))}"
            )
        return value
    if origin in (tuple, list):
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{source}: key '{key}' must be a list, got {value!r}")
        inner = args[0] if args else Any
        items = [_coerce(inner, v, source, f"{key}[{i}]") for i, v in enumerate(value)]
        return tuple(items) if origin is tuple else items
    if origin is dict:
        if not isinstance(value, dict):
            raise ConfigError(f"{source}: key '{key}' must be a mapping, got {value!r}")
        return dict(value)
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            value = _parse_float(value, source, key)
        value = float(value)
        if math.isnan(value):
            raise ConfigError(f"{source}: key '{key}' is NaN; give a number")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            if isinstance(value, float) and value.is_integer():
                return int(value)
            raise ConfigError(f"{source}: key '{key}' must be an integer, got {value!r}")
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{source}: key '{key}' must be true or false, got {value!r}")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{source}: key '{key}' must be a string, got {value!r}")
        return value
    return value


def _parse_float(value: Any, source: str, key: str) -> float:
    # YAML 1.1 reads "1e8" (no dot) as a string; accept it as a number.
    if isinstance(value, str):
        try:
            return float(value)
        except ValueError:
            pass
    raise ConfigError(f"{source}: key '{key}' must be a number, got {value!r}")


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
