"""Hostile and broken input (issue 9): every failure is one line on stderr naming the key
or file, exit code 2, no file left under the output path, nothing read that was not
asked for.  One test (or a parametrized family) per case of the issue, numbered as there.

Runs go through :func:`hystctl.cli.main` in-process.  Where a case must fail before
any computation, the orchestration functions are replaced by :func:`_no_numerics`,
which fails the test if it is ever called.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
import warnings
from pathlib import Path

import h5py
import numpy as np
import pytest
import typer
import yaml

from hystctl.cli import main
from hystctl.errors import ConfigError, value_repr
from hystctl.experiments.fit import FitConfig
from hystctl.io.config import from_mapping
from hystctl.io.files import clean_stale_temporaries, temporary_name, write_text_atomic
from tests.test_cli_simulate import write_config, write_pi

REPO = Path(__file__).resolve().parents[1]

#: Orchestration entry points of each command module (replaced by _no_numerics).
NUMERICS = {
    "hystctl.cli.fit": ("run_fit", "synthetic_experiments"),
    "hystctl.cli.invert": ("run_invert",),
    "hystctl.cli.synth": ("run_synth",),
    "hystctl.cli.simulate": ("run_checked_simulation", "obtain_controller"),
    "hystctl.cli.study": ("obtain_controller",),
    # every synthesis a study runs itself (the 50 Hz designs, the robust search)
    "hystctl.experiments.synth": ("run_synth",),
    "hystctl.cli.diagnose": ("run_diagnose", "synthetic_dataset"),
    "hystctl.cli.report": ("build_report",),
}


@pytest.fixture
def no_numerics(monkeypatch: pytest.MonkeyPatch) -> None:
    """Every command's orchestration fails the test if it is reached."""
    import importlib

    def _reached(*args, **kwargs):
        pytest.fail("the numerics ran before the bad input was refused")

    for module, names in NUMERICS.items():
        mod = importlib.import_module(module)
        for name in names:
            monkeypatch.setattr(mod, name, _reached)


def one_line_exit_2(capsys: pytest.CaptureFixture[str], argv: list[str]) -> str:
    """Run ``hystctl argv``; assert exit 2 and one line on stderr; return that line."""
    code = main(argv)
    captured = capsys.readouterr()
    err = captured.err
    assert code == 2, (code, err)
    assert err.count("\n") == 1 and err.startswith("hystctl: error: "), err
    assert "Traceback" not in err
    return err


def empty(path: Path) -> bool:
    """No file anywhere under ``path`` (it may not exist)."""
    return not path.exists() or not [p for p in path.rglob("*") if not p.is_dir()]


def _csv(path: Path, material: str = "test", field: str | None = None) -> Path:
    h = np.linspace(-1e5, 1e5, 20)
    rows = "".join(f"{field or repr(float(x))},{repr(float(np.tanh(x / 3e4) * 1e5))}\n"
                   for x in h)
    path.write_text(f"# hystctl-data: 1\n# material: {material}\nH,M\n{rows}")
    return path


# --- 1: a YAML alias bomb ---------------------------------------------------------------
def _bomb(levels: int = 9) -> str:
    lines = ["l0: &l0 [lol, lol, lol, lol, lol, lol, lol, lol, lol, lol]"]
    for k in range(1, levels + 1):
        lines.append(f"l{k}: &l{k} [" + ", ".join([f"*l{k - 1}"] * 10) + "]")
    return "\n".join(lines)


def test_1_alias_bomb_is_refused_fast(tmp_path: Path, capsys, no_numerics) -> None:
    text = _bomb().replace("\n", "\n  ")
    cfg = tmp_path / "bomb.yaml"
    cfg.write_text(f"aliases:\n  {text}\nmodel:\n  remanence: *l9\n")
    out = tmp_path / "out" / "fit.h5"
    start = time.perf_counter()
    err = one_line_exit_2(capsys, ["fit", str(cfg), "--out", str(out)])
    assert time.perf_counter() - start < 5.0  # was 47 s and 3 GB
    assert str(cfg) in err and "alias" in err
    assert empty(out.parent)


def test_1_error_formatter_is_bounded_for_any_value() -> None:
    # A value shared 2^60 ways (what an alias chain builds) is quoted in a few characters.
    value: object = "lol"
    for _ in range(60):
        value = [value, value]
    with pytest.raises(ConfigError) as info:
        from_mapping(FitConfig, {"model": {"remanence": value}}, source="c.yaml")
    assert "model.remanence" in str(info.value) and len(str(info.value)) < 300
    assert len(value_repr("x" * 10**6)) <= 60


# --- 2: a controller file cannot pull another file into a result ------------------------
SECRET = b"HYSTCTL-SECRET-7f3a9c-do-not-copy"


def _controller_file(path: Path, how: str, secret: Path) -> Path:
    write_pi(path)
    with h5py.File(path, "a") as f:
        g = f["controller"]
        if how == "external storage":
            del g["A"]
            g.create_dataset("A", shape=(1, 1), dtype="<f8", external=[(str(secret), 0, 8)])
        elif how == "external link":
            other = path.with_name("other.h5")
            write_pi(other)
            del f["controller"]
            f["controller"] = h5py.ExternalLink(str(other), "/controller")
        elif how == "soft link":
            g.move("A", "A_real")
            g["A"] = h5py.SoftLink("/controller/A_real")
        elif how == "virtual dataset":
            layout = h5py.VirtualLayout(shape=(1, 1), dtype="<f8")
            layout[:] = h5py.VirtualSource(str(path.with_name("src.h5")), "x", shape=(1, 1))
            del g["A"]
            g.create_virtual_dataset("A", layout)
    return path


@pytest.mark.parametrize("how", ["external storage", "external link", "soft link",
                                 "virtual dataset"])
def test_2_controller_file_reads_nothing_outside_itself(tmp_path: Path, capsys,
                                                        how: str) -> None:
    secret = tmp_path / "secret.bin"
    secret.write_bytes(SECRET * 4)
    ctrl = _controller_file(tmp_path / "ctrl.h5", how, secret)
    out = tmp_path / "out" / "sim.h5"
    err = one_line_exit_2(capsys, ["simulate", "case-ii", str(write_config(tmp_path)),
                                   "--controller-file", str(ctrl), "--out", str(out)])
    assert str(ctrl) in err and how.split()[-1] in err
    assert empty(out.parent)
    for p in tmp_path.rglob("*"):  # no byte of the secret anywhere but in itself
        if p.is_file() and p != secret:
            assert SECRET not in p.read_bytes(), p


def _two_files(tmp_path: Path) -> Path:
    data = tmp_path / "data"
    data.mkdir()
    _csv(data / "a.csv")
    _csv(data / "b.csv")
    return data


# --- 3: figures and summary.md are written atomically, after the result -----------------
class _Stub:
    """Stands in for a DiagnosisResult: the CLI only hands it to the stubs below."""


def _stub_diagnose(monkeypatch: pytest.MonkeyPatch, fail: bool) -> None:
    import hystctl.cli.diagnose as cli

    def plot(result, *paths):
        for path in paths:
            Path(path).write_bytes(b"\x89PNG new")
        return [Path(path) for path in paths]

    def write(path, *args, **kwargs):
        if fail:
            raise ConfigError("the result cannot be written (test)")
        Path(path).write_bytes(b"new result")
        return Path(path)

    monkeypatch.setattr(cli, "run_diagnose", lambda *a, **k: _Stub())
    monkeypatch.setattr(cli, "plot_diagnosis", plot)
    monkeypatch.setattr(cli, "markdown_summary", lambda r: "# new summary\n")
    monkeypatch.setattr(cli.diagnose_result, "write", write)


def test_3_failed_diagnose_leaves_no_new_figures(tmp_path: Path, capsys,
                                                 monkeypatch: pytest.MonkeyPatch) -> None:
    data = _two_files(tmp_path)
    out = tmp_path / "out"
    _stub_diagnose(monkeypatch, fail=True)
    one_line_exit_2(capsys, ["diagnose", str(data), "--out", str(out)])
    assert not out.exists()  # not even the folder it would have created
    # beside an old result, a failed run changes nothing and adds nothing
    out.mkdir()
    old = {n: out / n for n in ("diagnose.h5", "residuals.png", "summary.md")}
    for p in old.values():
        p.write_bytes(b"old")
    one_line_exit_2(capsys, ["diagnose", str(data), "--out", str(out)])
    assert sorted(p.name for p in out.iterdir()) == sorted(old)
    assert all(p.read_bytes() == b"old" for p in old.values())


def test_3_figures_are_renamed_only_after_the_result(tmp_path: Path, capsys,
                                                     monkeypatch: pytest.MonkeyPatch) -> None:
    import hystctl.cli.diagnose as cli

    data = _two_files(tmp_path)
    out = tmp_path / "out"
    _stub_diagnose(monkeypatch, fail=False)
    seen = {}

    def write(path, *args, **kwargs):
        seen["final names present"] = sorted(p.name for p in out.iterdir()
                                             if not p.name.startswith("."))
        Path(path).write_bytes(b"new result")
        return Path(path)

    monkeypatch.setattr(cli.diagnose_result, "write", write)
    monkeypatch.setattr(cli, "emit", lambda *a, **k: None)
    monkeypatch.setattr(_Stub, "summary", lambda self: {}, raising=False)
    for name in ("cause", "evidence", "holdout", "holdout_reason", "candidates", "also",
                 "static_base"):
        monkeypatch.setattr(_Stub, name, [] if name in ("holdout", "candidates", "also")
                            else "", raising=False)

    class _Fit:
        holdout_rmse = 0.0

    monkeypatch.setattr(_Stub, "base", _Fit, raising=False)
    monkeypatch.setattr(_Stub, "extended", _Fit, raising=False)
    monkeypatch.setattr(_Stub, "gain", 0.0, raising=False)
    monkeypatch.setattr(_Stub, "gain_split", 0.0, raising=False)
    assert main(["diagnose", str(data), "--out", str(out)]) == 0
    assert seen["final names present"] == []  # nothing under a final name before the result
    assert sorted(p.name for p in out.iterdir()) == [
        "diagnose.h5", "fingerprints.png", "residuals.png", "static.png", "summary.md"]


# --- 4: bad output paths are refused before any computation -----------------------------
def _commands(tmp_path: Path, out: Path) -> dict[str, list[str]]:
    data = tmp_path / "data"
    data.mkdir(exist_ok=True)
    _csv(data / "a.csv")
    sim = write_config(tmp_path)
    return {
        "fit": ["fit", "--data", str(data), "--out", str(out)],
        "invert": ["invert", "--out", str(out)],
        "synth": ["synth", "--h2", "--out", str(out)],
        "simulate": ["simulate", "case-ii", str(sim), "--out", str(out)],
        "study": ["study", "delta-h", "--out", str(out)],
        "diagnose": ["diagnose", str(data), "--out", str(out)],
        "diagnose-synth": ["diagnose-synth", str(out)],
        "report": ["report", str(tmp_path), "--out", str(out)],
    }


@pytest.mark.parametrize("command", ["fit", "invert", "synth", "simulate", "study",
                                     "diagnose", "diagnose-synth", "report"])
@pytest.mark.parametrize("problem", ["out is a folder", "parent is a file"])
def test_4_bad_output_path_before_computation(tmp_path: Path, capsys, no_numerics,
                                              command: str, problem: str) -> None:
    if problem == "out is a folder":
        out = tmp_path / "existing"
        out.mkdir()
        (out / "keep").write_text("x")
        if command in ("diagnose", "diagnose-synth"):  # their --out is a folder: a file
            out = out / "keep"
        fragment = "is a file" if command.startswith("diagnose") else "is a folder"
    else:
        blocker = tmp_path / "blocker"
        blocker.write_text("x")
        out = blocker / "sub" / "result.h5"
        fragment = "is a file, not a folder"
    err = one_line_exit_2(capsys, _commands(tmp_path, out)[command])
    assert fragment in err and str(out) in err
    assert not any(p.name.startswith(".") for p in tmp_path.rglob("*"))


def test_4_read_only_folder_before_computation(tmp_path: Path, capsys, no_numerics) -> None:
    """A folder that refuses new files.  Root writes into a mode-0555 folder, so as root
    the folder is /sys (read-only to everyone in a container)."""
    folder = tmp_path / "ro"
    folder.mkdir()
    os.chmod(folder, 0o555)
    if os.geteuid() == 0:
        folder = Path("/sys")
    before = sorted(os.listdir(folder))
    err = one_line_exit_2(capsys, ["invert", "--out", str(folder / "invert.h5")])
    assert "cannot write in folder" in err and str(folder) in err
    assert sorted(os.listdir(folder)) == before


# --- 5: binary and non-UTF-8 configs ----------------------------------------------------
@pytest.mark.parametrize("content,fragment", [
    (b"\xff\xfe\x00m\x00o\x00d", "not a UTF-8 text file"),
    (b"model:\n  remanence: 3.7e4\x00\x01\x02", "NUL byte"),
    (bytes(range(256)), "not a UTF-8 text file"),
])
@pytest.mark.parametrize("command", ["fit", "invert", "synth", "simulate", "study",
                                     "diagnose"])
def test_5_binary_config(tmp_path: Path, capsys, no_numerics, command: str,
                         content: bytes, fragment: str) -> None:
    cfg = tmp_path / "c.yaml"
    cfg.write_bytes(content)
    out = tmp_path / "out" / "r.h5"
    argv = {"fit": ["fit", str(cfg)], "invert": ["invert", str(cfg)],
            "synth": ["synth", "--h2", str(cfg)], "simulate": ["simulate", "case-ii", str(cfg)],
            "study": ["study", "delta-h", str(cfg)],
            "diagnose": ["diagnose", str(tmp_path), str(cfg)]}[command]
    err = one_line_exit_2(capsys, [*argv, "--out", str(out)])
    assert str(cfg) in err and fragment in err
    assert empty(out.parent)


# --- 6: out-of-range values are refused by key (or file) before the numerics ------------
@pytest.mark.parametrize("overrides,fragment", [
    ({"reference": {"end_time": 1e308}}, "reference.end_time"),
    ({"loop": {"control_rate": 1e9}}, "loop.control_rate"),
    ({"quadrature": {"coercive_points": 1_000_000, "interaction_points": 1_000_000}},
     "quadrature.coercive_points"),
])
def test_6_simulate_out_of_range(tmp_path: Path, capsys, no_numerics, overrides: dict,
                                 fragment: str) -> None:
    out = tmp_path / "out" / "sim.h5"
    err = one_line_exit_2(capsys, ["simulate", "case-ii",
                                   str(write_config(tmp_path, **overrides)),
                                   "--out", str(out)])
    assert fragment in err
    assert empty(out.parent)


def test_6_memory_limit_is_configurable(tmp_path: Path, capsys, no_numerics,
                                        monkeypatch: pytest.MonkeyPatch) -> None:
    out = tmp_path / "out" / "sim.h5"
    argv = ["simulate", "case-ii", str(write_config(tmp_path)), "--out", str(out)]
    monkeypatch.setenv("HYSTCTL_MAX_MEMORY", "1M")
    err = one_line_exit_2(capsys, argv)
    assert "reference.end_time x loop.control_rate" in err and "HYSTCTL_MAX_MEMORY" in err
    monkeypatch.setenv("HYSTCTL_MAX_MEMORY", "lots")
    assert "HYSTCTL_MAX_MEMORY" in one_line_exit_2(capsys, argv)
    assert empty(out.parent)


def test_6_remanence_1e308_names_the_key(tmp_path: Path, capsys, no_numerics) -> None:
    cfg = tmp_path / "fit.yaml"
    cfg.write_text("model:\n  remanence: 1.0e308\n")
    out = tmp_path / "out" / "fit.h5"
    err = one_line_exit_2(capsys, ["fit", str(cfg), "--out", str(out)])
    assert "model.remanence" in err and str(cfg) in err
    assert empty(out.parent)


def test_6_constant_field_names_the_file(tmp_path: Path, capsys, no_numerics) -> None:
    data = _csv(tmp_path / "flat.csv", field="1000.0")
    out = tmp_path / "out" / "fit.h5"
    err = one_line_exit_2(capsys, ["fit", "--data", str(data), "--out", str(out)])
    assert str(data) in err and "column 'H' is constant" in err
    assert empty(out.parent)


@pytest.mark.parametrize("action", ["always", "error"])
def test_6_numerical_warnings_become_one_line_naming_the_inputs(
        tmp_path: Path, capsys, monkeypatch: pytest.MonkeyPatch, action: str) -> None:
    import hystctl.cli.fit as cli

    def overflowing(*args, **kwargs):
        np.exp(np.array([1e4]))  # RuntimeWarning: overflow
        raise ConfigError("HEMParameters.remanence = inf must be finite")

    monkeypatch.setattr(cli, "run_fit", overflowing)
    data = _csv(tmp_path / "a.csv")
    out = tmp_path / "out" / "fit.h5"
    with warnings.catch_warnings():
        warnings.simplefilter(action)  # shown (recorded) or raised, as python -W would
        err = one_line_exit_2(capsys, ["fit", "--data", str(data), "--out", str(out)])
    assert "overflow" in err and str(data) in err
    assert ("remanence = inf" in err) == (action == "always")
    assert empty(out.parent)


def _bad_controller(path: Path, how: str) -> Path:
    write_pi(path)
    with h5py.File(path, "a") as f:
        g = f["controller"]
        if how == "string matrix":
            del g["A"]
            g["A"] = np.array([[b"zero"]])
        elif how == "object references":
            del g["A"]
            ds = g.create_dataset("A", shape=(1, 1), dtype=h5py.ref_dtype)
            ds[0, 0] = g["B"].ref
        elif how == "string gamma":
            g.attrs["gamma"] = "one"
        elif how == "complex matrix":
            del g["D"]
            g["D"] = np.array([[1 + 1j]])
    return path


@pytest.mark.parametrize("how,fragment", [
    ("string matrix", "controller matrix A"), ("object references", "controller matrix A"),
    ("string gamma", "gamma"), ("complex matrix", "controller matrix D"),
])
def test_6_malformed_controller_matrices(tmp_path: Path, capsys, how: str,
                                         fragment: str) -> None:
    ctrl = _bad_controller(tmp_path / "ctrl.h5", how)
    out = tmp_path / "out" / "sim.h5"
    err = one_line_exit_2(capsys, ["simulate", "case-ii", str(write_config(tmp_path)),
                                   "--controller-file", str(ctrl), "--out", str(out)])
    assert str(ctrl) in err and fragment in err
    assert empty(out.parent)


# --- 7: temporaries: found by .gitignore, removed by the next run -----------------------
def _dead_pid() -> int:
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


def test_7_stale_temporaries_are_ignored_by_git_and_cleaned(tmp_path: Path,
                                                            capsys) -> None:
    name = temporary_name(REPO / "results" / "fit.h5").name
    proc = subprocess.run(["git", "check-ignore", f"results/{name}", f"configs/{name}"],
                          cwd=REPO, capture_output=True, text=True)
    assert proc.stdout.split() == [f"results/{name}", f"configs/{name}"], name
    out = tmp_path / "out" / "invert.h5"
    out.parent.mkdir()
    dead = _dead_pid()
    stale = out.parent / f".invert.h5.hystctl-tmp-{dead}-0badf00d.h5"
    live = out.parent / f".invert.h5.hystctl-tmp-{os.getppid()}-0c0ffee0.h5"
    stale.write_bytes(b"partial")
    live.write_bytes(b"being written")
    cfg = tmp_path / "invert.yaml"
    cfg.write_text("quadrature: {coercive_points: 8, interaction_points: 8, "
                   "points_per_panel: 4}\nsignal: {sample_rate: 200.0, duration: 1.0}\n")
    assert main(["invert", str(cfg), "--out", str(out)]) == 0
    assert not stale.exists() and live.exists()  # a live process's temporary is kept
    assert sorted(p.name for p in out.parent.iterdir()) == sorted(
        [live.name, "invert.h5", "invert.png"])
    assert clean_stale_temporaries(out.parent) == []


# --- 8: one explicit mode for every file and folder, whatever the umask -----------------
def test_8_modes_under_umask_000(tmp_path: Path, capsys) -> None:
    cfg = tmp_path / "invert.yaml"
    cfg.write_text("quadrature: {coercive_points: 8, interaction_points: 8, "
                   "points_per_panel: 4}\nsignal: {sample_rate: 200.0, duration: 1.0}\n")
    old = os.umask(0)
    try:
        assert main(["invert", str(cfg), "--out", str(tmp_path / "a" / "b" / "inv.h5")]) == 0
        assert main(["diagnose-synth", str(tmp_path / "syn" / "data")]) == 0
        write_text_atomic(tmp_path / "md" / "summary.md", "# text\n")
    finally:
        os.umask(old)
    capsys.readouterr()
    made = [p for p in tmp_path.rglob("*") if p != cfg]
    assert len(made) > 10
    for p in made:
        want = 0o755 if p.is_dir() else 0o644
        assert p.stat().st_mode & 0o777 == want, (p, oct(p.stat().st_mode))


# --- 9: fit refuses a data set that mixes materials -------------------------------------
def test_9_fit_refuses_mixed_materials(tmp_path: Path, capsys, no_numerics) -> None:
    data = tmp_path / "data"
    data.mkdir()
    _csv(data / "a.csv", material="Terfenol-D")
    _csv(data / "b.csv", material="MnZn ferrite")
    out = tmp_path / "out" / "fit.h5"
    err = one_line_exit_2(capsys, ["fit", "--data", str(data), "--out", str(out)])
    assert "mixes materials" in err and "a.csv" in err and "b.csv" in err
    # the fit and validation sets together are one data set too
    err = one_line_exit_2(capsys, ["fit", "--data", str(data / "a.csv"), "--validate",
                                   str(data / "b.csv"), "--out", str(out)])
    assert "mixes materials" in err
    assert empty(out.parent)


# --- 10: symlink loops are named as such -----------------------------------------------
@pytest.mark.parametrize("where", ["inside the folder", "given directly"])
def test_10_symlink_loops(tmp_path: Path, capsys, no_numerics, where: str) -> None:
    data = tmp_path / "data"
    data.mkdir()
    _csv(data / "a.csv")
    (data / "loop.csv").symlink_to(data / "loop2.csv")
    (data / "loop2.csv").symlink_to(data / "loop.csv")
    target = data if where == "inside the folder" else data / "loop.csv"
    out = tmp_path / "out" / "fit.h5"
    err = one_line_exit_2(capsys, ["fit", "--data", str(target), "--out", str(out)])
    assert "symlink loop" in err and "loop" in err.split("symlink loop")[0]
    assert empty(out.parent)


def test_10_config_symlink_loop(tmp_path: Path, capsys, no_numerics) -> None:
    cfg = tmp_path / "c.yaml"
    cfg.symlink_to(cfg)
    err = one_line_exit_2(capsys, ["invert", str(cfg), "--out", str(tmp_path / "o.h5")])
    assert str(cfg) in err and "symlink loop" in err


# --- 11: fit records stable names, not deleted temporary paths --------------------------
def test_11_fit_records_stable_sources(tmp_path: Path, capsys,
                                       monkeypatch: pytest.MonkeyPatch) -> None:
    import hystctl.cli.fit as cli

    seen: list[list[str]] = []

    def capture(config, fit_exps, val_exps, **kwargs):
        seen.append([e.source for e in [*fit_exps, *val_exps]])
        raise typer.Exit(0)

    monkeypatch.setattr(cli, "run_fit", capture)
    cfg = tmp_path / "fit.yaml"
    cfg.write_text(yaml.safe_dump({"synthetic": {"samples_per_period": 100}}))
    for _ in range(2):
        assert main(["fit", str(cfg), "--out", str(tmp_path / "fit.h5")]) == 0
    assert seen[0] == seen[1] and len(seen[0]) >= 2
    for source in seen[0]:
        assert source.startswith("synthetic/") and source.endswith(".csv"), source
        assert not Path(source).is_absolute()


# --- 12: only plain decimal numbers in a CSV cell ---------------------------------------
@pytest.mark.parametrize("cell", ["1_000", "0x10", "\u0661\u0662", "1e", "--1", "1.2.3"])
def test_12_strict_csv_numbers(tmp_path: Path, capsys, no_numerics, cell: str) -> None:
    data = _csv(tmp_path / "a.csv")
    lines = data.read_text().splitlines()
    lines[5] = f"{cell},1.0"
    data.write_text("\n".join(lines) + "\n", encoding="utf-8")
    out = tmp_path / "out" / "fit.h5"
    err = one_line_exit_2(capsys, ["fit", "--data", str(data), "--out", str(out)])
    assert f"{data}:6: column 'H' is not a number" in err
    assert empty(out.parent)
