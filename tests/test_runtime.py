"""Pinned numerics (hystctl.runtime): the thread option, its errors and the provenance."""

from __future__ import annotations

import h5py
import pytest
from threadpoolctl import threadpool_info

from hystctl.cli import main
from hystctl.errors import ConfigError
from hystctl.runtime import (
    THREADS_ENV,
    numerics_provenance,
    pinned_threads,
    requested_threads,
)


def test_default_is_one_thread_and_the_variable_overrides_it(monkeypatch) -> None:
    monkeypatch.delenv(THREADS_ENV, raising=False)
    assert requested_threads() == 1
    monkeypatch.setenv(THREADS_ENV, "2")
    assert requested_threads() == 2
    assert requested_threads("3") == 3  # the option beats the variable


@pytest.mark.parametrize("bad", ["0", "-1", "two", "1.5", "9" * 50])
def test_bad_thread_counts_are_one_line_errors(bad: str, monkeypatch) -> None:
    with pytest.raises(ConfigError, match="--threads"):
        requested_threads(bad)
    monkeypatch.setenv(THREADS_ENV, bad)
    with pytest.raises(ConfigError, match=THREADS_ENV):
        requested_threads()


def test_pinned_threads_limits_every_blas_pool_and_is_recorded() -> None:
    with pinned_threads(1):
        assert all(p["num_threads"] == 1 for p in threadpool_info() if p["user_api"] == "blas")
        prov = numerics_provenance()
        assert prov["threads_requested"] == 1 and prov["blas_threads"] == 1
        assert "openblas" in prov["blas"] or "mkl" in prov["blas"]
    assert numerics_provenance()["threads_requested"] == -1


def test_every_result_stores_the_arithmetic_it_ran_on(tmp_path, capsys) -> None:
    out = tmp_path / "inv.h5"
    cfg = tmp_path / "inv.yaml"
    cfg.write_text("signal:\n  duration: 0.1\nquadrature:\n  coercive_points: 8\n"
                   "  interaction_points: 8\n")
    assert main(["invert", str(cfg), "--out", str(out), "--json", "--threads", "1"]) == 0
    with h5py.File(out) as f:
        attrs = dict(f.attrs)
    assert attrs["threads_requested"] == 1 and attrs["blas_threads"] == 1
    for key in ("blas", "numpy", "scipy", "openblas_coretype", "hystctl_version", "seed"):
        assert key in attrs


def test_a_bad_threads_option_exits_2_with_one_line(capsys) -> None:
    assert main(["info", "--threads", "zero"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--threads" in err[0]


class _Raises:
    def execute(self) -> dict:
        raise ValueError("no\nsecond line")


class _Gives:
    def execute(self) -> dict:
        return {"x": 1}


def test_one_failure_policy_for_every_runner() -> None:
    from hystctl.runs import Task, run_one
    from hystctl.runtime import failure, in_process

    counted: list[int] = []
    assert in_process(counted.append)([_Gives(), _Raises()]) == [
        {"x": 1}, {"error": "ValueError: no"}]
    assert counted == [1, 1]
    # the engine records the same line for a run that raises
    record = run_one(Task("no-such-command", {}, {}, 0))
    assert record["status"] == "failed"
    try:
        raise ValueError("command 'no-such-command' is not batchable")
    except ValueError as exc:
        assert record["error"].startswith(failure(exc))
