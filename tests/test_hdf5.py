"""HDF5 results: provenance, round trip, and atomic writes (no partial file on failure)."""

from __future__ import annotations

import os
import stat
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np
import pytest

from hystctl import __version__
from hystctl.errors import DataFormatError
from hystctl.io.config import config_hash
from hystctl.io.hdf5 import ORIGINAL_KEY, hdf5_name, read_result, write_result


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


def test_slash_in_a_key_is_not_a_group(tmp_path: Path) -> None:
    # "C/eta" (the fit's identifiable combination) would otherwise be stored as
    # group C holding eta, and read back as {"C": {"eta": ...}}.
    tree = {"identifiable": {"C/eta": 1.8e-9, "C*M_R": 9.3e-4},
            "truth": {"C/eta": 1.8e-9, "nested/group": {"a/b": np.arange(3)}}}
    path = write_result(tmp_path / "r.h5", tree, _Cfg(), seed=1, command="test")
    with h5py.File(path, "r") as f:
        assert isinstance(f["identifiable/C_over_eta"], h5py.Dataset)
        assert f["identifiable/C_over_eta"].attrs[ORIGINAL_KEY] == "C/eta"
        assert "C" not in f["identifiable"] and "C*M_R" in f["identifiable"]
        assert isinstance(f["truth/nested_over_group"], h5py.Group)
    back = read_result(path)
    assert back["identifiable"] == {"C/eta": 1.8e-9, "C*M_R": 9.3e-4}
    assert back["truth"]["C/eta"] == 1.8e-9
    np.testing.assert_array_equal(back["truth"]["nested/group"]["a/b"], np.arange(3))
    assert "@attrs" not in back["identifiable"]  # the bookkeeping attribute is hidden


def test_hdf5_name() -> None:
    assert hdf5_name("C/eta") == "C_over_eta"
    assert hdf5_name("C*M_R") == "C*M_R"
    assert hdf5_name(".") == "_."


def test_keys_that_collide_after_renaming_are_refused(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="both map to"):
        write_result(tmp_path / "r.h5", {"C/eta": 1.0, "C_over_eta": 2.0}, _Cfg(), seed=1,
                     command="test")
    assert list(tmp_path.iterdir()) == []


def test_result_file_is_world_readable(tmp_path: Path) -> None:
    # mkstemp creates 0600; a result is 0644 less the umask, like any other output.
    old = os.umask(0o022)
    try:
        path = write_result(tmp_path / "r.h5", {"x": 1.0}, _Cfg(), seed=1, command="test")
    finally:
        os.umask(old)
    assert stat.S_IMODE(path.stat().st_mode) == 0o644


# -- the result schemas (hystctl/results/) --------------------------------------------
@pytest.mark.parametrize("name, command", [
    ("fit", "fit"), ("invert", "invert"), ("synth", "synth"), ("diagnose", "diagnose"),
    ("study", "study"), ("sweep", "diagnose-sweep")])
def test_result_readers_refuse_a_file_of_another_command(tmp_path: Path, name: str,
                                                         command: str) -> None:
    # Each schema's reader checks the provenance attribute 'command' that write_result
    # stores: a file another command wrote is one line naming the file and the fix.
    import importlib

    module = importlib.import_module(f"hystctl.results.{name}")
    foreign = write_result(tmp_path / "x.h5", {"rows": {"a": np.zeros(2)}}, {}, None,
                           "simulate case-ii")
    with pytest.raises(DataFormatError) as info:
        module.read(foreign)
    message = str(info.value)
    assert "\n" not in message and str(foreign) in message
    assert f"not a {command} result" in message and f"'hystctl {command}'" in message
    own = write_result(tmp_path / "y.h5", {"@attrs": {"k": 1.0}}, {}, None, f"{command} x")
    if name not in ("study", "sweep"):  # those also need their tables
        assert module.read(own)["@attrs"]["k"] == 1.0
