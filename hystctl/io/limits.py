"""Resource guard: refuse, by key name, a config that would exhaust memory.

:func:`check_resources` runs on every config :func:`hystctl.io.config.load_config`
builds, before any numerics.  It estimates what the config implies -- samples
(``reference.end_time`` x ``loop.control_rate``, ``signal.duration`` x
``signal.sample_rate``, synthetic periods x samples per period, analysis frequency
points) and relays (``quadrature.coercive_points`` x ``quadrature.interaction_points``)
-- and the memory they need at a fixed number of bytes each, and refuses an
estimate over the limit (or one that is not a finite number) with one line that
names the keys.

The limit is :data:`DEFAULT_MEMORY_LIMIT`, or the environment variable
``HYSTCTL_MAX_MEMORY`` (bytes, or a number with a K, M, G or T suffix, powers of 1024).
Input files a user names are limited to a fraction of it (:func:`file_limit`).
"""

from __future__ import annotations

import dataclasses
import math
import os
import re
from collections.abc import Iterator
from typing import Any

from hystctl.errors import ConfigError

MEMORY_ENV = "HYSTCTL_MAX_MEMORY"
"""Environment variable that sets the memory limit [bytes, or K/M/G/T suffix]."""

DEFAULT_MEMORY_LIMIT = 4 * 2**30
"""Default memory limit [bytes] (4 GiB): every shipped config needs well under 1 %."""

BYTES_PER_SAMPLE = 16 * 8
"""Memory per time or frequency sample: about 16 float64 series and states [bytes]."""

BYTES_PER_RELAY = 8 * 8
"""Memory per relay of the quadrature: weights, thresholds, states, workspace [bytes]."""

CONFIG_MAX_BYTES = 2**20
"""Largest config file read [bytes] (the shipped ones are a few kB)."""

_SUFFIX = {"": 1, "K": 2**10, "M": 2**20, "G": 2**30, "T": 2**40}


def memory_limit() -> int:
    """The memory limit [bytes]: ``HYSTCTL_MAX_MEMORY`` or the default."""
    text = os.environ.get(MEMORY_ENV, "").strip()
    if not text:
        return DEFAULT_MEMORY_LIMIT
    m = re.fullmatch(r"([0-9]+(?:\.[0-9]*)?)\s*([KMGT]?)(?:i?B)?", text, re.IGNORECASE)
    if not m:
        raise ConfigError(f"{MEMORY_ENV}={text[:40]!r}: give bytes or a number with K, M, G "
                          "or T (e.g. 8G)")
    return int(float(m.group(1)) * _SUFFIX[m.group(2).upper()])


def file_limit() -> int:
    """Largest data or result file read [bytes]: a quarter of the memory limit (parsed
    text takes several times its size in memory)."""
    return memory_limit() // 4


def _human(n: float) -> str:
    if not math.isfinite(n):
        return "an unbounded amount"
    for unit, size in (("TiB", 2**40), ("GiB", 2**30), ("MiB", 2**20), ("KiB", 2**10)):
        if n >= size:
            return f"{n / size:.3g} {unit}"
    return f"{n:.0f} B"


def _get(node: Any, dotted: str) -> Any:
    for name in dotted.split("."):
        node = getattr(node, name, None)
        if node is None:
            return None
    return node


def _num(*values: Any) -> bool:
    return all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values)


#: (keys whose product is the count, what they count, bytes each)
_RULES: tuple[tuple[tuple[str, ...], str, int], ...] = (
    (("coercive_points", "interaction_points"), "relays", BYTES_PER_RELAY),
    (("reference.end_time", "loop.control_rate"), "closed-loop samples", BYTES_PER_SAMPLE),
    (("duration", "sample_rate"), "samples", BYTES_PER_SAMPLE),
    (("samples_per_period", "periods"), "samples per amplitude", BYTES_PER_SAMPLE),
    (("points", "f_min", "f_max"), "frequency points", BYTES_PER_SAMPLE),
)


def _count(node: Any, keys: tuple[str, ...]) -> float | None:
    values = [_get(node, k) for k in keys]
    if not _num(*values):
        return None
    if keys[0] == "points":
        return float(values[0])
    count = 1.0
    for v in values:
        count *= float(v)
    if keys[0] == "reference.end_time" and getattr(_get(node, "checks"), "halved_step", False):
        count *= 3.0  # the halved-step re-run at twice the rate
    return count


def estimates(config: Any, prefix: str = "") -> Iterator[tuple[str, str, float, float]]:
    """(keys, what, count, bytes) for each size the dataclass tree ``config`` implies."""
    if not dataclasses.is_dataclass(config) or isinstance(config, type):
        return
    for keys, what, each in _RULES:
        count = _count(config, keys)
        if count is not None:
            named = " x ".join(f"{prefix}{k}" for k in keys[:2])
            yield named, what, count, count * each if math.isfinite(count) else math.inf
    for f in dataclasses.fields(config):
        yield from estimates(getattr(config, f.name), f"{prefix}{f.name}.")


def check_resources(config: Any, source: str) -> None:
    """Refuse ``config`` (from ``source``) if any estimate exceeds :func:`memory_limit`.

    Raises
    ------
    ConfigError
        One line naming the keys, the estimate and the limit.
    """
    limit = memory_limit()
    for keys, what, count, size in estimates(config):
        if not (math.isfinite(size) and size <= limit):
            counted = f"{count:.3g}" if math.isfinite(count) else "an unbounded number of"
            raise ConfigError(
                f"{source}: {keys} imply {counted} {what} (~{_human(size)} of memory), over "
                f"the {_human(limit)} limit; lower them (or raise {MEMORY_ENV})")
