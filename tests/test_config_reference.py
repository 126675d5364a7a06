"""docs/config.md is generated from the config dataclasses and must not rot.

The page is the output of ``python -m hystctl.config_reference`` (``make docs``);
these tests fail when it is stale, when a config field's docstring gives no
[unit], or when a key of a shipped config is missing from the reference.
"""

from __future__ import annotations

import difflib
from dataclasses import dataclass
from pathlib import Path

import pytest
import yaml

from hystctl.config_reference import COMMANDS, missing_units, render, sections, unit_of

ROOT = Path(__file__).resolve().parents[1]


def test_docs_config_md_is_current() -> None:
    page = (ROOT / "docs" / "config.md").read_text()
    fresh = render()
    diff = list(difflib.unified_diff(page.splitlines(), fresh.splitlines(),
                                     "docs/config.md", "generated", n=0, lineterm=""))
    assert not diff, "docs/config.md is stale; run `make docs`:\n" + "\n".join(diff[:40])


def test_every_config_field_states_its_unit() -> None:
    offenders = missing_units()
    assert offenders == [], (
        "config fields without a [unit] in their numpydoc Attributes entry: "
        + ", ".join(offenders))


def test_a_field_without_a_unit_is_reported() -> None:
    @dataclass(frozen=True)
    class Toy:
        """A toy section.

        Attributes
        ----------
        width : float
            Has a unit [m].
        bounds : float
            Bounded to [lo, hi], which is an interval, not a unit.
        """

        width: float = 1.0
        bounds: float = 2.0
        undocumented: int = 3

    assert missing_units((Toy,)) == ["Toy.bounds", "Toy.undocumented"]


@pytest.mark.parametrize("text, unit", [
    ("Drive amplitude [A/m].", "A/m"),
    ("Sampling rate [Hz]; must exceed twice the frequency.", "Hz"),
    ("Bounded to [initial / f, initial * f] [1].", "1"),
    ("No unit here.", None),
])
def test_unit_is_the_last_bracket_without_a_comma(text: str, unit: str | None) -> None:
    assert unit_of(text) == unit


def _leaves(cls: type) -> tuple[set[str], set[str]]:
    leaves, groups = set(), set()
    for path, _, rows, _ in sections(cls):
        groups.add(path)
        leaves.update(f"{path}.{r.key}" if path else r.key for r in rows)
    return leaves, groups


def _undocumented(mapping: dict, leaves: set[str], groups: set[str], prefix: str = "") -> list:
    bad = []
    for key, value in mapping.items():
        path = f"{prefix}{key}"
        if path in leaves:
            continue
        if path in groups and isinstance(value, dict):
            bad += _undocumented(value, leaves, groups, path + ".")
        else:
            bad.append(path)
    return bad


_CLASS_OF = {shipped: cls for _, cls, shipped in COMMANDS}
SHIPPED = sorted((ROOT / "configs").glob("*.yaml"))


@pytest.mark.parametrize("path", SHIPPED, ids=[p.name for p in SHIPPED])
def test_every_key_of_the_shipped_configs_is_in_the_reference(path: Path) -> None:
    # configs/<command>[-variant].yaml belongs to the command's config class
    shipped = f"configs/{path.stem.split('-')[0]}.yaml"
    cls = _CLASS_OF[shipped]
    leaves, groups = _leaves(cls)
    mapping = yaml.safe_load(path.read_text()) or {}
    assert _undocumented(mapping, leaves, groups) == []
