"""The measured-data format (docs/data-format.md): every rule, a round trip, the real files."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from hystctl.errors import DataFormatError
from hystctl.io.data import read_dataset, read_experiment, write_experiment
from hystctl.measurements import MU0, Experiment

HEAD = "# hystctl-data: 1\n# material: test\n"


def _rows(n: int = 12, cols: str = "t,H,M,strain") -> str:
    k = len(cols.split(","))
    body = "\n".join(",".join(str(float(i + j)) for j in range(k)) for i in range(n))
    return f"{cols}\n{body}\n"


GOOD = HEAD + _rows()


def _with_row(text: str, row_index: int, new_row: str) -> str:
    """Replace data row ``row_index`` (0-based) of ``text``."""
    lines = text.splitlines()
    header = next(i for i, line in enumerate(lines) if not line.startswith("#"))
    lines[header + 1 + row_index] = new_row
    return "\n".join(lines) + "\n"


# Each bad file -> a fragment of its message, including the line number.  Line
# numbers: the two metadata lines are lines 1-2, the header line 3, data row k is 4+k.
BAD_FILES = {
    "empty": ("", ":1: file is empty"),
    "only-whitespace": ("\n  \n", ":1: file is empty"),
    "no-header": (HEAD, ":2: no header row"),  # the file ends at line 2, before any header
    "version": ("# hystctl-data: 2\n" + _rows(), ":1: unsupported format version"),
    "missing-H": (HEAD + _rows(cols="t,M"), ":3: missing required column 'H'"),
    "missing-M-and-B": (HEAD + _rows(cols="t,H,strain"), ":3: missing column 'M'"),
    "unit-brackets": (HEAD + _rows(cols="t,H[kA/m],M"), ":3: column 'H[kA/m]' has unit suffix"),
    "unit-underscore": (HEAD + _rows(cols="t,H_kA/m,M"), "unit suffix 'kA/m'"),
    "unit-parens": (HEAD + _rows(cols="t,H,M,y (um)"), "convert the column to m"),
    "unknown-column": (HEAD + _rows(cols="t,H,M,foo"), "unknown column 'foo'"),
    "duplicate-column": (HEAD + _rows(cols="H,M,H[A/m]"), "column 'H' appears twice"),
    "too-few-cells": (_with_row(GOOD, 3, "3.0,4.0,5.0"), ":7: row has 3 cells"),
    "too-many-cells": (_with_row(GOOD, 0, "0,1,2,3,4"), ":4: row has 5 cells"),
    "non-numeric": (_with_row(GOOD, 3, "3.0,4.0,abc,6.0"),
                    ":7: column 'M' is not a number ('abc'); fix or remove the row"),
    "nan": (_with_row(GOOD, 5, "5.0,6.0,nan,8.0"), ":9: column 'M' is 'nan' (NaN or inf)"),
    "inf": (_with_row(GOOD, 6, "6.0,-inf,8.0,9.0"), ":10: column 'H' is '-inf'"),
    "time-not-increasing": (_with_row(GOOD, 4, "3.0,5.0,6.0,7.0"),
                            ":8: time t = 3.0 s does not increase"),
    "time-repeated": (_with_row(GOOD, 1, "0.0,2.0,3.0,4.0"), ":5: time t = 0.0 s"),
    "too-few-rows": (HEAD + _rows(n=9), ":3: only 9 data rows"),
}


@pytest.mark.parametrize("name", list(BAD_FILES))
def test_bad_file_is_rejected_with_file_and_line(name: str, tmp_path: Path) -> None:
    text, fragment = BAD_FILES[name]
    path = tmp_path / f"{name}.csv"
    path.write_text(text)
    with pytest.raises(DataFormatError) as info:
        read_experiment(path)
    message = str(info.value)
    assert message.startswith(str(path)), message
    assert fragment in message, message
    assert "\n" not in message


def test_good_file_reads(tmp_path: Path) -> None:
    path = tmp_path / "good.csv"
    path.write_text(GOOD)
    exp = read_experiment(path)
    assert len(exp) == 12
    np.testing.assert_array_equal(exp.time, np.arange(12.0))
    np.testing.assert_array_equal(exp.strain, np.arange(12.0) + 3)
    assert exp.metadata == {"hystctl-data": "1", "material": "test"}
    assert exp.name == "good" and exp.material == "test"


def test_unit_suffix_with_si_unit_is_accepted(tmp_path: Path) -> None:
    # The column's own SI unit as a suffix is documented as accepted.
    path = tmp_path / "si.csv"
    rows = "".join(f"{k}.0,{100.0 * (k - 6)},{0.01 * (k - 6)},1e-4\n" for k in range(12))
    path.write_text(HEAD + "t[s],H[A/m],B (T),strain[1]\n" + rows)  # |B| <= 0.06 T
    exp = read_experiment(path)
    assert exp.strain is not None and exp.time is not None


def test_magnetization_from_flux_density(tmp_path: Path) -> None:
    # data-format.md: where M is absent, M = B/mu0 - H.
    h = np.linspace(-100.0, 100.0, 20)
    b = 1e-3 * h
    path = tmp_path / "bh.csv"
    rows = "\n".join(f"{float(x)!r},{float(y)!r}" for x, y in zip(h, b, strict=True))
    path.write_text("H,B\n" + rows + "\n")
    exp = read_experiment(path)
    np.testing.assert_allclose(exp.magnetization, b / MU0 - h, rtol=1e-15)
    assert exp.time is None


def test_unknown_metadata_keys_are_kept_and_comments_ignored(tmp_path: Path) -> None:
    path = tmp_path / "meta.csv"
    path.write_text("# hystctl-data: 1\n# operator: J. Doe\n# a comment\n# note: a: b\n"
                    + _rows(cols="H,M"))
    exp = read_experiment(path)
    assert exp.metadata["operator"] == "J. Doe"
    assert exp.metadata["note"] == "a: b"


def test_round_trip_write_read(tmp_path: Path) -> None:
    rng = np.random.default_rng(1)
    n = 57
    exp = Experiment(
        name="round trip",
        field=rng.normal(size=n) * 1e4,
        magnetization=rng.normal(size=n) * 1e5,
        time=np.cumsum(rng.uniform(0.1, 1.0, size=n)),
        strain=rng.normal(size=n) * 1e-4,
        temperature=300 + rng.normal(size=n),
        metadata={"material": "Terfenol-D", "custom_key": "kept", "frequency_Hz": "1"},
    )
    path = write_experiment(tmp_path / "sub" / "rt.csv", exp)
    text = path.read_text()
    assert text.startswith("# hystctl-data: 1\n")
    back = read_experiment(path)
    for attr in ("field", "magnetization", "time", "strain", "temperature"):
        # Full-precision repr(): the arrays must come back bit for bit.
        np.testing.assert_array_equal(getattr(back, attr), getattr(exp, attr))
    assert back.displacement is None and back.current is None
    assert back.name == "round trip"
    assert back.metadata["custom_key"] == "kept" and back.frequency == 1.0
    assert list(tmp_path.joinpath("sub").iterdir()) == [path]  # no temporary left over


def test_write_refuses_nan(tmp_path: Path) -> None:
    exp = Experiment(name="x", field=np.array([0.0, np.nan]), magnetization=np.zeros(2))
    with pytest.raises(DataFormatError, match="NaN or inf"):
        write_experiment(tmp_path / "x.csv", exp)
    assert not list(tmp_path.iterdir())


def test_dataset_folder_sorted_and_errors(tmp_path: Path) -> None:
    for name in ("b.csv", "a.csv"):
        (tmp_path / name).write_text(HEAD + _rows(cols="H,M"))
    (tmp_path / "ignored.txt").write_text("not data")
    exps = read_dataset([tmp_path])
    assert [Path(e.source).name for e in exps] == ["a.csv", "b.csv"]
    assert len(read_dataset(tmp_path / "a.csv")) == 1
    with pytest.raises(DataFormatError, match="not found"):
        read_dataset([tmp_path / "missing.csv"])
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(DataFormatError, match="no \\*.csv"):
        read_dataset([empty])


def test_real_measured_files_read(measured_dir: Path) -> None:
    # ../shared/data/measured/README.md: 4 ferrite loops of 129 samples, 3 steel
    # loops of 256, columns H, B, M with M = B/mu0 - H.
    for material, count, rows in (("mnzn-ferrite", 4, 129), ("m130-27s-steel", 3, 256)):
        exps = read_dataset([measured_dir / material])
        assert len(exps) == count
        for exp in exps:
            assert len(exp) == rows and exp.time is None
            assert np.all(np.isfinite(exp.magnetization))
            assert np.ptp(exp.magnetization) > 0
            # Both B and M are in the files; the reader uses M.  The file's M
            # matches B/mu0 - H to the digits it was written with: per row, within
            # half a unit in the last written place of each of B (divided by mu0),
            # M and H (the rounding of three decimal numbers).
            h, b, m, bound = _hbm_with_rounding(Path(exp.source))
            np.testing.assert_array_equal(exp.magnetization, m)
            np.testing.assert_array_equal(exp.field, h)
            assert np.all(np.abs(m - (b / MU0 - h)) <= bound * (1 + 1e-9)), exp.source
        amplitudes = [float(np.max(np.abs(e.field))) for e in exps]
        assert amplitudes == sorted(amplitudes)  # file names sort by amplitude


def _last_place(token: str) -> float:
    """The unit in the last written decimal place of a number token, e.g. 0.0934735 -> 1e-7."""
    mantissa, _, exponent = token.strip().lower().partition("e")
    decimals = len(mantissa.split(".")[1]) if "." in mantissa else 0
    return 10.0 ** (int(exponent or 0) - decimals)


def _hbm_with_rounding(path: Path):
    """H, B, M columns of a measured file and the per-row rounding bound on M - (B/mu0 - H)."""
    lines = [ln for ln in path.read_text().splitlines() if ln.strip() and not ln.startswith("#")]
    cols = lines[0].split(",")
    rows = [ln.split(",") for ln in lines[1:]]
    ih, ib, im = (cols.index(c) for c in ("H", "B", "M"))
    h, b, m = (np.array([float(r[i]) for r in rows]) for i in (ih, ib, im))
    bound = np.array([0.5 * (_last_place(r[ib]) / MU0 + _last_place(r[im]) + _last_place(r[ih]))
                      for r in rows])
    return h, b, m, bound


def test_last_place() -> None:
    assert _last_place("0.0934735") == pytest.approx(1e-7)
    assert _last_place("1188745") == 1.0
    assert _last_place("1.5e-3") == pytest.approx(1e-4)
