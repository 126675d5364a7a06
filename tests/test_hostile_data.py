"""Hostile measured-data files and folders (``hystctl/io/data.py``): each case through the
CLI in-process returns 2 with one stderr line ``hystctl: error: ...`` that names the file
or link, quotes no text of a file outside the data folder, and leaves nothing under the
output path.  Numbered as in the audit:

1. a data-folder link that leaves the folder, and symlink loops in the folder;
2. no file contents in a message (a secret line outside, whole header lines);
3. row, byte, file-count and total-size bounds, checked before parsing;
4. non-finite and absurd cells (per-column physical bounds);
5. tab-, semicolon- and space-separated headers.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import pytest

from hystctl.errors import DataFormatError
from hystctl.io.data import (
    MAX_DATA_BYTES,
    MAX_DATA_FILES,
    MAX_DATA_ROWS,
    MAX_DATASET_BYTES,
    MAX_MAGNITUDE,
    QUOTE_LIMIT,
    data_files,
    line_count,
    read_dataset,
)
from hystctl.io.data import datafile as data_module  # the parser
from tests.test_hostile_input import _csv, empty, one_line_exit_2

REPO = Path(__file__).resolve().parents[1]
FIT_CONFIG = REPO / "configs" / "fit.yaml"
SECRET = "HYSTCTL-SECRET-LINE-4b1d-do-not-print"


def _secret(path: Path, rows: int = 20) -> Path:
    """A file outside the data folder: a secret first line, then valid-looking rows."""
    path.write_text(f"{SECRET}\n" + "1.0,2.0\n" * rows)
    return path


def _folder(tmp_path: Path, name: str = "data") -> Path:
    folder = tmp_path / name
    folder.mkdir()
    _csv(folder / "a.csv")
    return folder


def _argv(command: str, data: Path, tmp_path: Path) -> tuple[list[str], Path]:
    """The argv of ``command`` on data ``data`` and its output path."""
    if command == "fit":
        out = tmp_path / "out" / "o.h5"
        return ["fit", str(FIT_CONFIG), "--data", str(data), "--out", str(out)], out
    out = tmp_path / "out"
    return ["diagnose", str(data), "--out", str(out)], out


def refused(capsys: pytest.CaptureFixture[str], tmp_path: Path, data: Path,
            named: str | Path, command: str = "fit") -> str:
    """Run ``command`` on ``data``: exit 2, one line naming ``named``, no secret, no output."""
    argv, out = _argv(command, data, tmp_path)
    err = one_line_exit_2(capsys, argv)
    assert str(named) in err, err
    assert SECRET not in err and SECRET[:12] not in err, err
    assert empty(out), list(out.rglob("*"))
    return err


# --- 1: links that leave the folder, symlink loops ------------------------------------
@pytest.mark.parametrize("command", ["fit", "diagnose"])
def test_1_link_out_of_the_folder_is_refused(tmp_path: Path, capsys, command: str) -> None:
    folder = _folder(tmp_path)
    link = folder / "b.csv"
    os.symlink(_secret(tmp_path / "outside.csv"), link)
    err = refused(capsys, tmp_path, folder, link, command)
    assert "leaves the data folder" in err and "name it directly" in err
    assert "outside.csv" not in err  # the link is named, not its target


def test_1_link_out_through_a_linked_subfolder_is_refused(tmp_path: Path, capsys) -> None:
    folder = _folder(tmp_path)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    _secret(elsewhere / "x.csv")
    os.symlink(elsewhere, folder / "sub")
    os.symlink("sub/x.csv", folder / "b.csv")  # relative, looks inside, resolves outside
    err = refused(capsys, tmp_path, folder, folder / "b.csv")
    assert "leaves the data folder" in err


def test_1_link_to_a_large_file_outside_is_not_read(tmp_path: Path, capsys) -> None:
    folder = _folder(tmp_path)
    big = tmp_path / "big.csv"
    with open(big, "wb") as f:
        f.write(SECRET.encode() + b"\n")
        f.truncate(4 * MAX_DATA_BYTES)  # sparse: no time to write, no disk
    os.symlink(big, folder / "b.csv")
    start = time.perf_counter()
    refused(capsys, tmp_path, folder, folder / "b.csv")
    assert time.perf_counter() - start < 5.0


@pytest.mark.parametrize("target", [".", "..", "../.."])
def test_1_directory_link_to_the_folder_or_above_is_a_loop(tmp_path: Path, capsys,
                                                           target: str) -> None:
    folder = _folder(tmp_path)
    link = folder / "again"
    os.symlink(target, link)
    err = refused(capsys, tmp_path, folder, link, "diagnose")
    assert "symlink loop" in err


@pytest.mark.parametrize("name", ["x", "x.csv"])
def test_1_links_pointing_at_each_other_are_a_loop(tmp_path: Path, capsys, name: str) -> None:
    folder = _folder(tmp_path)
    os.symlink("y", folder / name)
    os.symlink(name, folder / "y")
    err = refused(capsys, tmp_path, folder, folder, "diagnose")
    assert "symlink loop" in err


def test_1_broken_data_link_is_named(tmp_path: Path, capsys) -> None:
    folder = _folder(tmp_path)
    os.symlink(tmp_path / "gone.csv", folder / "b.csv")
    err = refused(capsys, tmp_path, folder, folder / "b.csv")
    assert "broken symlink" in err


def test_1_links_inside_the_folder_are_read(tmp_path: Path) -> None:
    folder = _folder(tmp_path)
    (folder / "sub").mkdir()
    _csv(folder / "sub" / "c.csv")
    os.symlink("a.csv", folder / "b.csv")
    os.symlink(folder / "sub" / "c.csv", folder / "c.csv")  # absolute, still inside
    os.symlink(tmp_path / "nowhere", folder / "notes.txt")  # broken, but not data: ignored
    exps = read_dataset(folder)
    assert [Path(e.source).name for e in exps] == ["a.csv", "b.csv", "c.csv"]
    assert [p.name for p in data_files([folder])] == ["a.csv", "b.csv", "c.csv"]


def test_1_a_file_named_directly_is_read_wherever_it_is(tmp_path: Path) -> None:
    outside = _csv(tmp_path / "elsewhere.csv")
    folder = tmp_path / "data"
    folder.mkdir()
    os.symlink(outside, folder / "b.csv")
    assert len(read_dataset([folder / "b.csv"])) == 1  # the user named the link itself
    folder_link = tmp_path / "data-link"
    os.symlink(_folder(tmp_path, "real"), folder_link)
    assert len(read_dataset(folder_link)) == 1  # a folder named through a link


# --- 2: no file contents in a message ----------------------------------------------------
def test_2_a_one_cell_header_is_not_quoted(tmp_path: Path, capsys) -> None:
    # A file named directly, whose first line is a secret: the message says what is wrong
    # with the header without printing the line.
    path = _secret(tmp_path / "notes.csv")
    err = refused(capsys, tmp_path, path, path)
    assert ":1:" in err and "only cell" in err and "comma" in err


def test_2_long_header_cells_are_shortened(tmp_path: Path, capsys) -> None:
    path = tmp_path / "wide.csv"
    cell = "Z" * 500
    path.write_text(f"H,M,{cell}\n" + "1.0,2.0,3.0\n" * 12)
    err = refused(capsys, tmp_path, path, path)
    assert "unknown column 'ZZZ" in err and "Z" * (QUOTE_LIMIT + 1) not in err


def test_2_row_errors_name_the_header_line_not_its_text(tmp_path: Path, capsys) -> None:
    path = tmp_path / "short.csv"
    path.write_text("# note: x\nH,M\n1.0,2.0\n1.0\n" + "1.0,2.0\n" * 12)
    err = refused(capsys, tmp_path, path, f"{path}:4:")
    assert "header (line 2) has 2" in err and "H,M" not in err


def test_2_cells_and_metadata_are_quoted_shortened(tmp_path: Path, capsys) -> None:
    path = tmp_path / "cell.csv"
    path.write_text("H,M\n" + "1.0,2.0\n" * 5 + f"1.0,{'Q' * 300}\n" + "1.0,2.0\n" * 6)
    err = refused(capsys, tmp_path, path, f"{path}:7:")
    assert "not a number" in err and "Q" * (QUOTE_LIMIT + 1) not in err
    path.write_text(f"# hystctl-data: {'V' * 300}\nH,M\n" + "1.0,2.0\n" * 12)
    err = refused(capsys, tmp_path, path, f"{path}:1:")
    assert "format version" in err and "V" * 20 not in err


# --- 3: bounds before parsing ------------------------------------------------------------
def test_3_line_count_is_what_splitlines_gives() -> None:
    for text in ["", "a", "a\n", "a\r\nb", "a\rb\r", "\n\n", "a\x0cb\u2028c\r\n", "\r\n\r",
                 "x\x85y", "1,2\r" * 7]:
        assert line_count(text) == len(text.splitlines()), repr(text)


def test_3_too_many_rows_is_refused_before_parsing(tmp_path: Path, capsys) -> None:
    # short rows past the bound, the first of them bad: had the rows been parsed before
    # the bound was checked, the bad cell would be the error
    path = tmp_path / "long.csv"
    path.write_text("H,M\n0,zz\n" + "0,0\n" * MAX_DATA_ROWS)
    start = time.perf_counter()
    err = refused(capsys, tmp_path, path, path)
    assert time.perf_counter() - start < 5.0
    assert f"{MAX_DATA_ROWS + 2} lines" in err and f"{MAX_DATA_ROWS}-line bound" in err
    assert "split the record" in err and "decimate" in err and "zz" not in err


def test_3_carriage_return_rows_are_counted_too() -> None:
    text = "H,M\r" + "0,0\r" * MAX_DATA_ROWS  # old-Mac line ends: no "\n" at all
    with pytest.raises(DataFormatError, match="lines, over the"):
        data_module.parse_experiment(text, source="cr.csv")


def test_3_too_many_bytes_is_refused_before_reading(tmp_path: Path, capsys) -> None:
    path = tmp_path / "huge.csv"
    with open(path, "wb") as f:
        f.write(f"H,M\n{SECRET}\n".encode())
        f.truncate(MAX_DATA_BYTES + 1)
    err = refused(capsys, tmp_path, path, path)
    assert f"{MAX_DATA_BYTES + 1} bytes" in err and f"{MAX_DATA_BYTES}-byte bound" in err
    assert "split the record" in err


def test_3_too_many_files_is_refused(tmp_path: Path, capsys) -> None:
    folder = tmp_path / "many"
    folder.mkdir()
    for k in range(MAX_DATA_FILES + 1):
        (folder / f"f{k:05d}.csv").touch()
    err = refused(capsys, tmp_path, folder, folder, "diagnose")
    assert f"over {MAX_DATA_FILES} data files" in err


def test_3_too_many_files_over_several_folders_is_refused(tmp_path: Path) -> None:
    folders = []
    for name in ("a", "b"):
        folder = tmp_path / name
        folder.mkdir()
        for k in range(MAX_DATA_FILES // 2 + 1):
            (folder / f"f{k:05d}.csv").touch()
        folders.append(folder)
    with pytest.raises(DataFormatError, match=f"over {MAX_DATA_FILES} data files"):
        data_files(folders)


def test_3_too_many_bytes_in_all_is_refused(tmp_path: Path, capsys) -> None:
    folder = tmp_path / "heavy"
    folder.mkdir()
    each = MAX_DATA_BYTES  # each file within its bound, the set over its own
    for k in range(MAX_DATASET_BYTES // each + 1):
        with open(folder / f"f{k}.csv", "wb") as f:
            f.truncate(each)
    err = refused(capsys, tmp_path, folder, folder / "f0.csv")
    assert f"{MAX_DATASET_BYTES}-byte bound for a data set" in err


# --- 4: non-finite and absurd cells ------------------------------------------------------
def _with_cell(path: Path, column: str, cell: str) -> Path:
    """A valid file of columns t, H, M, B, strain, y, I, T with ``cell`` in ``column``
    on data row 6 (line 9: two metadata lines, the header on line 3)."""
    header = ["t", "H", "M", "B", "strain", "y", "I", "T"]
    rows = []
    for k in range(12):
        row = [str(0.1 * k), str(1e3 * (k - 6)), "5e5", "0.6", "1e-4", "1e-5", "1.5", "300"]
        if k == 5:
            row[header.index(column)] = cell
        rows.append(",".join(row))
    path.write_text("# hystctl-data: 1\n# material: test\n" + ",".join(header) + "\n"
                    + "\n".join(rows) + "\n")
    return path


@pytest.mark.parametrize("cell", ["inf", "-inf", "nan", "1e400", "-1e400", "Infinity"])
def test_4_non_finite_cells_are_refused(tmp_path: Path, capsys, cell: str) -> None:
    path = _with_cell(tmp_path / "d.csv", "H", cell)
    err = refused(capsys, tmp_path, path, f"{path}:9:", "diagnose")
    assert "column 'H'" in err and "finite" in err


@pytest.mark.parametrize("column", list(MAX_MAGNITUDE))
def test_4_absurd_cells_are_refused_per_column(tmp_path: Path, capsys, column: str) -> None:
    bound = MAX_MAGNITUDE[column]
    path = _with_cell(tmp_path / "d.csv", column, repr(-1.5 * bound))
    err = refused(capsys, tmp_path, path, f"{path}:9:", "diagnose")
    assert f"column '{column}'" in err and "physical bound" in err and "SI units" in err


def test_4_the_cell_1e308_is_refused(tmp_path: Path, capsys) -> None:
    path = _with_cell(tmp_path / "d.csv", "M", "1e308")
    err = refused(capsys, tmp_path, path, f"{path}:9:", "diagnose")
    assert "column 'M' = 1e+308 A/m" in err and "|M| <= 1e+08 A/m" in err


def test_4_cells_at_the_bounds_are_read(tmp_path: Path, capsys) -> None:
    # within the bounds; B and M at theirs are refused by the physics checks instead
    # (no material reaches 1e4 T or 1e8 A/m: a unit error, named with the likely unit)
    for column, bound in MAX_MAGNITUDE.items():
        if column == "t":  # t must increase: a bound value mid-file would not
            continue
        path = _with_cell(tmp_path / f"{column}.csv", column, repr(-bound))
        if column in ("B", "M"):
            err = refused(capsys, tmp_path, path, f"{path}:9:", "diagnose")
            assert f"column '{column}' reaches" in err and "beyond the physical" not in err
        else:
            assert len(read_dataset(path)) == 1


# --- 5: separators other than commas -----------------------------------------------------
@pytest.mark.parametrize(("sep", "name"), [("\t", "tab"), (";", "semicolon"),
                                           (" ", "space"), ("  ", "space")])
def test_5_other_separators_are_named(tmp_path: Path, capsys, sep: str, name: str) -> None:
    path = tmp_path / "d.csv"
    path.write_text(f"# material: test\nH{sep}B\n" + f"1.0{sep}2.0\n" * 12)
    err = refused(capsys, tmp_path, path, f"{path}:2:")
    assert f"the header is {name}-separated; this format uses commas" in err


def test_5_a_unit_suffix_with_a_space_is_not_a_separator(tmp_path: Path) -> None:
    path = tmp_path / "d.csv"
    path.write_text("H (A/m),B (T)\n" + "".join(f"{k}.0,0.{k}\n" for k in range(12)))
    assert len(read_dataset(path)) == 1


def test_5_a_tab_separated_row_says_so(tmp_path: Path, capsys) -> None:
    path = tmp_path / "d.csv"
    path.write_text("H,M\n" + "1.0,2.0\n" * 4 + "1.0\t2.0\n" + "1.0,2.0\n" * 8)
    err = refused(capsys, tmp_path, path, f"{path}:6:")
    assert "row has 1 cells" in err and "tab-separated" in err


# --- through a sweep ---------------------------------------------------------------------
def test_sweep_fit_refuses_a_link_out_before_any_run(tmp_path: Path, capsys) -> None:
    folder = _folder(tmp_path)
    os.symlink(_secret(tmp_path / "outside.csv"), folder / "b.csv")
    cfg = tmp_path / "fit.yaml"
    cfg.write_text(f"data: [{str(folder)!r}]\n")
    out = tmp_path / "sweep"
    err = one_line_exit_2(capsys, ["sweep", "fit", str(cfg), "--out", str(out)])
    assert str(folder / "b.csv") in err and SECRET not in err
    assert empty(out)
