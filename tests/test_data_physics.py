"""Physics checks on reading measured data (``hystctl.io.data.check_physics``): a column
in the wrong unit is refused in one line naming the file, the column, the likely unit and
the conversion.  The loops are the measured MnZn ferrite of ``shared/data/measured``
(columns H [A/m], B [T], M [A/m]) with one column rescaled as a user's export would."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest

from hystctl.cli import main
from hystctl.errors import DataFormatError
from hystctl.io.data import (
    MAX_FLUX_DENSITY,
    MAX_MAGNETIZATION,
    MAX_SUSCEPTIBILITY,
    read_dataset,
    read_experiment,
)

FERRITE = "mnzn-ferrite/loop_1_Hmax_8.csv"  # |H| <= 8 A/m, |B| <= 0.093 T, |M| <= 7.4e4 A/m


def _rescaled(measured_dir: Path, tmp_path: Path, factors: dict[str, float],
              drop: tuple[str, ...] = ()) -> Path:
    """The measured ferrite loop with each column of ``factors`` multiplied by its factor
    and the columns ``drop`` left out (metadata kept, header names unchanged)."""
    lines = (measured_dir / FERRITE).read_text().splitlines()
    meta = [line for line in lines if line.startswith("#")]
    rows = list(csv.reader(line for line in lines if not line.startswith("#")))
    header, body = rows[0], rows[1:]
    keep = [k for k, name in enumerate(header) if name not in drop]
    out = [",".join(header[k] for k in keep)]
    for row in body:
        out.append(",".join(repr(float(row[k]) * factors.get(header[k], 1.0)) for k in keep))
    path = tmp_path / "loop.csv"
    path.write_text("\n".join([*meta, *out]) + "\n")
    return path


def _refused(capsys: pytest.CaptureFixture[str], tmp_path: Path, path: Path) -> str:
    """``hystctl fit --data path``: exit 2, one line naming the file, no traceback."""
    out = tmp_path / "out" / "fit.h5"
    assert main(["fit", "--data", str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith(f"hystctl: error: {path}:"), err
    assert "Traceback" not in err and not out.parent.exists()
    return err


def test_the_measured_loops_read(measured_dir: Path) -> None:
    for material in ("mnzn-ferrite", "m130-27s-steel"):
        for exp in read_dataset(measured_dir / material):
            chi = np.ptp(exp.magnetization) / np.ptp(exp.field)
            assert np.max(np.abs(exp.magnetization)) < MAX_MAGNETIZATION
            assert chi < MAX_SUSCEPTIBILITY / 10  # measured: 3e3 to 2e4


def test_b_in_millitesla(measured_dir: Path, tmp_path: Path, capsys) -> None:
    # the ferrite: B exported in mT under a 'B' header (no M column)
    path = _rescaled(measured_dir, tmp_path, {"B": 1e3}, drop=("M",))
    err = _refused(capsys, tmp_path, path)
    assert "column 'B' reaches |B| = 93" in err and f"beyond the {MAX_FLUX_DENSITY:g} T" in err
    assert err.rstrip().endswith("B looks like mT: convert it to T (divide by 1000)")
    # in gauss: 0.093 T is 930 G, the steel's 1.5 T is 15000 G; a larger B names gauss
    path = _rescaled(measured_dir, tmp_path, {"B": 4e4}, drop=("M",))
    with pytest.raises(DataFormatError, match=r"B looks like gauss \(G\): convert it to T "
                       r"\(divide by 10000\)"):
        read_experiment(path)


def test_h_in_kiloampere_per_metre(measured_dir: Path, tmp_path: Path, capsys) -> None:
    # the same loop with H in kA/m under an 'H' header: 0.016 kA/m of field range for
    # 1.5e5 A/m of magnetization is a susceptibility of 9e6
    path = _rescaled(measured_dir, tmp_path, {"H": 1e-3})
    err = _refused(capsys, tmp_path, path)
    assert "column 'H' spans only 0.016" in err and "a susceptibility of 9.3e+06" in err
    assert "H looks like kA/m" in err and "(kA/m: multiply by 1000)" in err
    # from B alone (M = B / mu0 - H) the same
    path = _rescaled(measured_dir, tmp_path, {"H": 1e-3}, drop=("M",))
    with pytest.raises(DataFormatError, match="H looks like kA/m"):
        read_experiment(path)
    # and in A/m it reads
    assert read_experiment(_rescaled(measured_dir, tmp_path, {})).field.max() == 7.9813


def test_m_too_large(measured_dir: Path, tmp_path: Path, capsys) -> None:
    # M computed from B in mT (or in mA/m): 1000 times too large
    path = _rescaled(measured_dir, tmp_path, {"M": 1e3}, drop=("B",))
    err = _refused(capsys, tmp_path, path)
    assert "column 'M' reaches |M| = 7.4" in err and "beyond the 3e+06 A/m" in err
    assert err.rstrip().endswith("M looks 1000 times too large (a column in mA/m, or "
                                 "computed from B in mT): convert it to A/m (divide by 1000)")


@pytest.mark.parametrize(("column", "value", "refused"), [
    ("B", 0.99 * MAX_FLUX_DENSITY, False), ("B", 1.01 * MAX_FLUX_DENSITY, True),
    ("M", 0.99 * MAX_MAGNETIZATION, False), ("M", 1.01 * MAX_MAGNETIZATION, True)])
def test_the_bounds(tmp_path: Path, column: str, value: float, refused: bool) -> None:
    # a loop (secant susceptibility below 1e4) whose largest |B| or |M| is ``value``
    field = np.linspace(-1e3, 1e3, 40)
    shape = np.tanh(field / 300.0)
    values = value * shape / np.max(np.abs(shape))
    path = tmp_path / "b.csv"
    path.write_text(f"H,{column}\n" + "".join(
        f"{float(h)!r},{float(v)!r}\n" for h, v in zip(field, values, strict=True)))
    if refused:
        with pytest.raises(DataFormatError, match=f"column '{column}' reaches"):
            read_experiment(path)
    else:
        assert read_experiment(path).field.size == 40


def test_the_susceptibility_bound(tmp_path: Path) -> None:
    # 2 A/m of field range: 1.9e6 A/m of magnetization reads, 2.1e6 A/m does not
    field = np.linspace(-1.0, 1.0, 40)
    for span, refused in ((0.95 * MAX_SUSCEPTIBILITY, False),
                          (1.05 * MAX_SUSCEPTIBILITY, True)):
        path = tmp_path / "chi.csv"
        path.write_text("H,M\n" + "".join(f"{float(h)!r},{float(span * h)!r}\n" for h in field))
        if refused:
            with pytest.raises(DataFormatError, match="a susceptibility of 1.05e"):
                read_experiment(path)
        else:
            assert read_experiment(path).field.size == 40
