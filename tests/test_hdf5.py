"""HDF5 results: provenance, round trip, and atomic writes (no partial file on failure)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from hystctl import __version__
from hystctl.io.config import config_hash
from hystctl.io.hdf5 import read_result, write_result


@dataclass(frozen=True)
class _Cfg:
    seed: int = 7
    gain: float = 1.5


def test_round_trip_keeps_data_config_and_provenance(tmp_path: Path) -> None:
    tree = {
        "series": {"t": np.linspace(0, 1, 5), "@attrs": {"unit": "s", "meta": {"a": 1}}},
        "scalar": 3.25,
        "label": "major loop",
    }
    path = write_result(tmp_path / "r.h5", tree, _Cfg(), seed=7, command="test")
    back = read_result(path)
    np.testing.assert_array_equal(back["series"]["t"], tree["series"]["t"])
    assert back["series"]["@attrs"]["unit"] == "s"
    assert back["scalar"] == 3.25 and back["label"] == "major loop"
    assert back["config"] == {"seed": 7, "gain": 1.5}
    attrs = back["@attrs"]
    assert attrs["hystctl_version"] == __version__
    assert attrs["seed"] == 7 and attrs["command"] == "test"
    assert attrs["config_hash"] == config_hash(_Cfg())


def test_failed_write_leaves_no_file(tmp_path: Path) -> None:
    class Boom:
        def __array__(self, *args, **kwargs):
            raise RuntimeError("cannot serialize")

    target = tmp_path / "out.h5"
    with pytest.raises(RuntimeError):
        write_result(target, {"bad": Boom()}, _Cfg(), seed=1, command="test")
    assert list(tmp_path.iterdir()) == []


def test_overwrite_replaces_previous_result(tmp_path: Path) -> None:
    target = tmp_path / "out.h5"
    write_result(target, {"x": 1.0}, _Cfg(), seed=1, command="test")
    write_result(target, {"x": 2.0}, _Cfg(), seed=1, command="test")
    assert read_result(target)["x"] == 2.0
    assert [p.name for p in tmp_path.iterdir()] == ["out.h5"]
