"""Fuzz the edges (issue 9): every input either loads or fails with one line and exit 2.

Targets: the YAML config loader (through ``fit``, ``invert``, ``simulate`` and ``synth``),
the data-file reader (through ``fit --data``), the controller reader (through
``simulate --controller-file``), the simulation-result reader, the run store's records
(:class:`hystctl.runs.Store`) and the ``model`` group of fit and diagnose results
(through ``simulate --model``).  Inputs: random
mutations (byte flips, insertions, deletions, truncation) of the shipped / valid
files, random bytes, deep nesting, huge numbers, and HDF5 controllers whose matrices
and attributes have random types and shapes.

Each input runs through :func:`hystctl.cli.main` in-process with stderr captured.
The computation after loading is replaced by ``typer.Exit(0)``: exit 0 means the
input loaded.  Anything but exit 0, or exit 2 with one line and no traceback, fails;
so does any file under the output path.

Budget: hypothesis runs derandomized (the ``hystctl`` profile of conftest.py) with
the ``max_examples`` below; each example takes milliseconds, and the whole module
about 15 s on one core of the 2-core test machine (``make test`` runs it).
"""

from __future__ import annotations

import contextlib
import io
import shutil
import tempfile
from pathlib import Path

import h5py
import numpy as np
import pytest
import typer
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from hystctl.cli import main
from hystctl.errors import DataFormatError
from hystctl.results.simulate import read_closed_loop_result
from tests.test_cli_simulate import write_config, write_pi

REPO = Path(__file__).resolve().parents[1]
FUZZ = settings(max_examples=60, deadline=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture,
                                       HealthCheck.too_slow])

#: command -> (its shipped config, the module whose computation is replaced, names)
LOADERS = {
    "fit": ("fit.yaml", "hystctl.cli.fit", ("synthetic_experiments", "run_fit")),
    "invert": ("invert.yaml", "hystctl.cli.invert", ("run_invert",)),
    "simulate": ("simulate.yaml", "hystctl.cli.simulate", ("obtain_controller",)),
    "synth": ("synth.yaml", "hystctl.cli.synth", ("run_synth",)),
}


def _loaded(*args, **kwargs):
    raise typer.Exit(0)


@pytest.fixture
def stop_after_loading(monkeypatch: pytest.MonkeyPatch) -> None:
    import importlib

    for _, module, names in LOADERS.values():
        for name in names:
            monkeypatch.setattr(importlib.import_module(module), name, _loaded)
    monkeypatch.setattr("hystctl.cli.simulate.run_checked_simulation", _loaded)


def check_run(argv: list[str], out: Path) -> int:
    """Run ``hystctl argv``: exit 0, or exit 2 with one line; nothing under ``out``."""
    err, std = io.StringIO(), io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(std):
        code = main(argv)
    text = err.getvalue()
    assert code in (0, 2), (code, text)
    if code == 2:
        assert text.count("\n") == 1 and text.startswith("hystctl: error: "), text
        assert len(text) <= 1100
    else:
        assert text == "", text
    assert "Traceback" not in text
    assert not out.exists() or not any(p.is_file() for p in out.rglob("*")), argv
    return code


def mutate(data: bytes, edits: list[tuple[int, str, int]], cut: int | None) -> bytes:
    """``data`` with byte ``edits`` (position, flip|insert|delete|set, byte) and cut."""
    buf = bytearray(data)
    for pos, op, byte in edits:
        if not buf:
            break
        pos %= len(buf)
        if op == "flip":
            buf[pos] ^= 1 << (byte % 8)
        elif op == "insert":
            buf.insert(pos, byte)
        elif op == "delete":
            del buf[pos]
        else:
            buf[pos] = byte
    if cut is not None:
        buf = buf[: cut % (len(buf) + 1)]
    return bytes(buf)


EDITS = st.lists(st.tuples(st.integers(0, 10**6), st.sampled_from(
    ["flip", "insert", "delete", "set"]), st.integers(0, 255)), max_size=6)
CUT = st.none() | st.integers(0, 10**6)
HUGE = st.sampled_from(["1e999", "-1e999", "1e308", "9" * 5000, ".nan", ".inf", "-.inf",
                        "0x7fffffffffffffff", "1_000", "1e-400", "!!binary AAAA",
                        "2024-13-45", "*undefined", "&a [*a]", "{", "'"])


class Scratch:
    """A fresh folder per example (hypothesis reuses the test's fixtures)."""

    def __enter__(self) -> Path:
        self.path = Path(tempfile.mkdtemp(prefix="hystctl-fuzz-"))
        return self.path

    def __exit__(self, *exc) -> None:
        shutil.rmtree(self.path, ignore_errors=True)


def _argv(command: str, cfg: Path, out: Path) -> list[str]:
    head = {"synth": ["synth", "--h2"], "simulate": ["simulate", "case-ii"]}.get(
        command, [command])
    return [*head, str(cfg), "--out", str(out / "r.h5")]


# --- the YAML config loader --------------------------------------------------------------
@FUZZ
@given(command=st.sampled_from(sorted(LOADERS)), edits=EDITS, cut=CUT)
def test_mutated_shipped_configs(stop_after_loading, command: str, edits, cut) -> None:
    text = (REPO / "configs" / LOADERS[command][0]).read_bytes()
    with Scratch() as tmp:
        cfg = tmp / "c.yaml"
        cfg.write_bytes(mutate(text, edits, cut))
        check_run(_argv(command, cfg, tmp / "out"), tmp / "out")


@FUZZ
@given(command=st.sampled_from(sorted(LOADERS)), line=st.integers(0, 200), value=HUGE)
def test_shipped_configs_with_hostile_values(stop_after_loading, command: str, line: int,
                                             value: str) -> None:
    lines = (REPO / "configs" / LOADERS[command][0]).read_text().splitlines()
    keyed = [i for i, s in enumerate(lines) if ":" in s and not s.lstrip().startswith("#")]
    i = keyed[line % len(keyed)]
    key = lines[i].split(":", 1)[0]
    lines[i] = f"{key}: {value}"
    with Scratch() as tmp:
        cfg = tmp / "c.yaml"
        cfg.write_text("\n".join(lines) + "\n")
        check_run(_argv(command, cfg, tmp / "out"), tmp / "out")


@FUZZ
@given(data=st.binary(max_size=400) | st.builds(
    lambda depth, kind: "model:\n  remanence: " + ("[" * depth + "]" * depth if kind else
                                                   "{a: " * depth + "1" + "}" * depth),
    st.integers(1, 3000), st.booleans()).map(str.encode))
def test_random_bytes_and_deep_nesting_as_config(stop_after_loading, data: bytes) -> None:
    with Scratch() as tmp:
        cfg = tmp / "c.yaml"
        cfg.write_bytes(data)
        check_run(_argv("fit", cfg, tmp / "out"), tmp / "out")


# --- the data-file reader ----------------------------------------------------------------
def _valid_csv() -> bytes:
    h = np.linspace(-8e4, 8e4, 24)
    rows = "".join(f"{i * 0.01!r},{x!r},{np.tanh(x / 3e4) * 1e5!r},{1e-9 * x!r}\n"
                   for i, x in enumerate(h))
    return f"# hystctl-data: 1\n# material: test\nt,H,M,strain\n{rows}".encode()


CELL = st.one_of(st.floats(allow_nan=True, allow_infinity=True).map(repr),
                 st.text(max_size=12), HUGE, st.just("1" * 400))


@FUZZ
@given(edits=EDITS, cut=CUT, row=st.integers(0, 30), col=st.integers(0, 3), cell=CELL,
       raw=st.binary(max_size=200), which=st.integers(0, 2))
def test_data_file_reader(stop_after_loading, edits, cut, row: int, col: int, cell: str,
                          raw: bytes, which: int) -> None:
    base = _valid_csv()
    if which == 0:
        data = mutate(base, edits, cut)
    elif which == 1:
        lines = base.decode().splitlines()
        k = 3 + row % (len(lines) - 3)
        cells = lines[k].split(",")
        cells[col] = cell
        lines[k] = ",".join(cells)
        data = ("\n".join(lines) + "\n").encode("utf-8", "surrogatepass")
    else:
        data = raw
    with Scratch() as tmp:
        f = tmp / "d.csv"
        f.write_bytes(data)
        check_run(["fit", "--data", str(f), "--out", str(tmp / "out" / "fit.h5")],
                  tmp / "out")


# --- the controller reader ---------------------------------------------------------------
def _run_controller(path: Path, tmp: Path) -> int:
    cfg = write_config(tmp)
    return check_run(["simulate", "case-ii", str(cfg), "--controller-file", str(path),
                      "--out", str(tmp / "out" / "sim.h5")], tmp / "out")


@FUZZ
@given(edits=EDITS, cut=CUT)
def test_mutated_controller_bytes(stop_after_loading, edits, cut) -> None:
    with Scratch() as tmp:
        good = write_pi(tmp / "good.h5").read_bytes()
        bad = tmp / "ctrl.h5"
        bad.write_bytes(mutate(good, edits, cut))
        _run_controller(bad, tmp)


MATRIX = hnp.arrays(
    dtype=st.sampled_from([np.float64, np.float32, np.int32, np.bool_, np.complex128,
                           np.dtype("S4")]),
    shape=hnp.array_shapes(min_dims=0, max_dims=3, min_side=0, max_side=3))
#: h5py cannot write a str or bytes attribute with a NUL in it (a VLEN string), so no
#: text or bytes value has one
ATTR = st.one_of(st.floats(allow_nan=True), st.integers(-2**63, 2**63 - 1),
                 st.text(st.characters(blacklist_characters="\x00"), max_size=8),
                 st.binary(max_size=8).filter(lambda b: b"\x00" not in b), st.booleans(),
                 st.lists(st.floats(allow_nan=False), max_size=3))


@FUZZ
@given(mats=st.dictionaries(st.sampled_from("ABCD"), MATRIX, max_size=4),
       attrs=st.dictionaries(st.sampled_from(["kind", "gamma"]), ATTR, max_size=2),
       drop=st.lists(st.sampled_from(["A", "B", "C", "D", "kind", "gamma"]), max_size=2))
def test_controller_of_random_types_and_shapes(stop_after_loading, mats, attrs, drop) -> None:
    with Scratch() as tmp:
        path = write_pi(tmp / "ctrl.h5")
        with h5py.File(path, "a") as f:
            g = f["controller"]
            for name, value in mats.items():
                del g[name]
                g[name] = value
            for name, value in attrs.items():
                g.attrs[name] = value
            for name in drop:
                if name in g:
                    del g[name]
                elif name in g.attrs:
                    del g.attrs[name]
        _run_controller(path, tmp)


# --- the simulation-result reader --------------------------------------------------------
@pytest.fixture(scope="module")
def simulation_file(tmp_path_factory) -> bytes:
    tmp = tmp_path_factory.mktemp("sim")
    write_pi(tmp / "synth-h2-ii.h5")
    cfg = write_config(tmp, checks={"halved_step": False, "no_tone": False})
    with contextlib.redirect_stdout(io.StringIO()):
        assert main(["simulate", "case-ii", str(cfg), "--out", str(tmp / "sim.h5")]) == 0
    return (tmp / "sim.h5").read_bytes()


@settings(FUZZ, max_examples=40)
@given(edits=EDITS, cut=CUT)
def test_mutated_simulation_results(simulation_file: bytes, edits, cut) -> None:
    with Scratch() as tmp:
        path = tmp / "sim.h5"
        path.write_bytes(mutate(simulation_file, edits, cut))
        try:
            result = read_closed_loop_result(path)
        except DataFormatError as exc:
            message = str(exc)
            assert message.startswith(str(path)) and "\n" not in message.strip()
        else:
            assert result.t.shape == result.y.shape


# --- the run store's records -------------------------------------------------------------
def _valid_record(key: str) -> dict:
    from hystctl.runs import record_digest

    record = {"key": key, "status": "done", "error": "",
              "summary": {"max_error_um": 1.25, "rows": [1, 2.5, None], "case": "case-ii"},
              "task": {"command": "simulate", "seed": 3}}
    record["digest"] = record_digest(record)
    return record


JSON_VALUE = st.recursive(st.none() | st.booleans() | st.floats(allow_nan=False) |
                          st.integers() | st.text(max_size=6),
                          lambda inner: st.lists(inner, max_size=3) |
                          st.dictionaries(st.text(max_size=4), inner, max_size=3),
                          max_leaves=8)


@FUZZ
@given(edits=EDITS, cut=CUT)
def test_mutated_store_records(edits, cut) -> None:
    # A mutated record is trusted only when it still parses to exactly what was written
    # (its digest): anything else is missing, noted once, and never an exception.
    import json

    from hystctl.runs import Store

    key = "ab" + "1" * 62
    original = _valid_record(key)
    with Scratch() as tmp:
        notes: list[str] = []
        store = Store(tmp, note=notes.append)
        path = store.path(key)
        path.parent.mkdir(parents=True)
        path.write_bytes(mutate(json.dumps(original).encode(), edits, cut))
        record = store.done(key)
        assert record is None or record == original
        assert len(notes) == (0 if record is not None else 1)


@FUZZ
@given(field=st.sampled_from(["key", "status", "summary", "error", "digest", "task"]),
       value=JSON_VALUE, redigest=st.booleans())
def test_store_records_of_random_shape(field: str, value, redigest: bool) -> None:
    import json

    from hystctl.runs import Store, record_digest

    key = "cd" + "2" * 62
    record = _valid_record(key)
    record[field] = value
    if redigest and field != "digest":
        record["digest"] = record_digest(record)  # a forger who recomputes the digest
    with Scratch() as tmp:
        store = Store(tmp, note=lambda line: None)
        path = store.path(key)
        path.parent.mkdir(parents=True)
        path.write_text(json.dumps(record))
        got = store.done(key)
        if got is not None:  # trusted only in the right shape, with its own digest
            assert got["key"] == key and got["status"] == "done"
            assert isinstance(got["summary"], dict) and got["digest"] == record_digest(got)


# --- the model group of fit and diagnose results -----------------------------------------
def _model_file(path: Path, written_by: str) -> Path:
    """A minimal fit or diagnose result as ``--model`` reads it."""
    import dataclasses

    from hystctl.experiments.fit import FitConfig
    from hystctl.io.hdf5 import write_result
    from hystctl.models.parameters import HEMParameters

    if written_by == "fit":
        tree = {"model": {"@attrs": dataclasses.asdict(HEMParameters())}}
        config = FitConfig()
    else:
        values = {"coercive_field_mean": 300.0, "coercive_width": 7000.0,
                  "interaction_width": 2.0e4, "irreversible_magnetization": 7.0e5,
                  "reversible_susceptibility": 0.5}
        tree = {"@attrs": {"static_base": "parametric", "cause": "none"},
                "base": {"@attrs": {"cause": "none"}, "values": {"@attrs": values}}}
        config = {"diagnose": {}}
    return write_result(path, tree, config, None, written_by)


@FUZZ
@given(written_by=st.sampled_from(["fit", "diagnose"]),
       attrs=st.dictionaries(st.sampled_from(
           ["coercive_field_mean", "remanence", "reciprocal_slope", "coercive_density",
            "coercive_width", "interaction_width", "irreversible_magnetization",
            "cause", "density_scale"]), ATTR, max_size=3),
       drop=st.lists(st.sampled_from(["coercive_field_mean", "remanence", "cause",
                                      "coercive_width", "interaction_spread"]), max_size=2))
def test_model_groups_of_random_types(stop_after_loading, written_by: str, attrs,
                                      drop) -> None:
    with Scratch() as tmp:
        path = _model_file(tmp / "model.h5", written_by)
        with h5py.File(path, "a") as f:
            group = f["model"] if written_by == "fit" else f["base"]
            targets = [group] if written_by == "fit" else [group, group["values"]]
            for name, value in attrs.items():
                for g in targets:
                    if name in g.attrs or name == "cause":
                        g.attrs[name] = value
            for name in drop:
                for g in targets:
                    if name in g.attrs:
                        del g.attrs[name]
        cfg = write_config(tmp)
        reference = str(path) if written_by == "fit" else f"{path}#base"
        check_run(["simulate", "case-ii", str(cfg), "--model", reference, "--out",
                   str(tmp / "out" / "s.h5")], tmp / "out")
