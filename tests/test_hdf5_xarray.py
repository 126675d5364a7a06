"""HDF5 results for the ecosystem: a simulate result opened with xarray (h5netcdf engine)
has ``t`` as the dimension and coordinate of its time series, every dataset its own
``units``, and hystctl still reads the file back (the dimension-scale references are
never followed)."""

from __future__ import annotations

import json
from pathlib import Path

import h5py
import numpy as np
import pytest

from hystctl.cli import main
from hystctl.io.hdf5 import ATTRS, SCALE, UNITS, read_result, write_result
from hystctl.results.simulate import SERIES_UNITS, read_closed_loop_result
from tests.test_cli_simulate import write_config, write_pi

xr = pytest.importorskip("xarray")
pytest.importorskip("h5netcdf")

#: The cheapest simulate of tests/test_cli_simulate.py, without its checks (0.6 s of
#: loop at 20 kHz, a PI controller, 16 x 16 relays).
NO_CHECKS = {"halved_step": False, "settled": False, "ensemble": "never", "no_tone": False}


@pytest.fixture(scope="module")
def simulated(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("sim")
    cfg = write_config(folder, checks=NO_CHECKS)
    write_pi(folder / "synth-h2-ii.h5")
    out = folder / "sim.h5"
    assert main(["simulate", "case-ii", str(cfg), "--out", str(out), "--json"]) == 0
    return out


def test_xarray_opens_the_series_with_a_time_coordinate(simulated: Path) -> None:
    with xr.open_dataset(simulated, group="series", engine="h5netcdf") as ds:
        assert list(ds.dims) == ["t"]
        assert "t" in ds.coords and ds["t"].attrs["units"] == "s"
        assert not [d for d in ds.dims if str(d).startswith("phony_dim")]
        for name, unit in SERIES_UNITS.items():
            assert ds[name].dims == ("t",) and ds[name].attrs["units"] == unit, name
        t = ds["t"].values
        assert t.dtype.kind == "f" and t[0] == 0.0 and t.size == int(0.6 * 20_000) + 1
        np.testing.assert_allclose(ds["e"].values, ds["r"].values - ds["y"].values)
        # the group's JSON of every unit is kept for older readers
        assert json.loads(ds.attrs["units"]) == SERIES_UNITS
        # a selection by time, as a user of xarray would
        assert ds["y"].sel(t=0.3, method="nearest").size == 1


def test_hystctl_still_reads_it(simulated: Path) -> None:
    back = read_closed_loop_result(simulated)
    assert back.case == "case-ii" and back.t.size == int(0.6 * 20_000) + 1
    tree = read_result(simulated)
    assert "DIMENSION_LIST" not in str(tree) and "REFERENCE_LIST" not in str(tree)
    with h5py.File(simulated) as f:
        assert f["series/t"].is_scale
        assert f["series/M"].dims[0][0] == f["series/t"]


def test_scale_and_units_of_any_tree(tmp_path: Path) -> None:
    # the tree keys: units for every named dataset; the scale attached to the datasets
    # of its length only
    tree = {"g": {ATTRS: {"note": "x"}, UNITS: {"t": "s", "a/b": "m"}, SCALE: "t",
                  "t": np.arange(5.0), "a/b": np.ones(5), "other": np.ones(3)}}
    path = write_result(tmp_path / "r.h5", tree, {"test": 1}, None, "test")
    with h5py.File(path) as f:
        g = f["g"]
        assert g["t"].attrs["units"] == "s" and g["a_over_b"].attrs["units"] == "m"
        assert "units" not in g["other"].attrs
        assert len(g["a_over_b"].dims[0]) == 1 and len(g["other"].dims[0]) == 0
    back = read_result(path)["g"]
    assert sorted(back) == [ATTRS, "a/b", "other", "t"] and back[ATTRS] == {"note": "x"}
