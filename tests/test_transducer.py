"""Transducer model (21) and the controller container / HDF5 group."""

from __future__ import annotations

import control
import h5py
import numpy as np
import pytest
import scipy.signal

from hystctl.control.analysis import physical_loop
from hystctl.control.controller import Controller
from hystctl.control.plant import plant_system
from hystctl.control.statespace import zoh
from hystctl.errors import ConfigError, DataFormatError, SynthesisError
from hystctl.io.controller import controller_tree, read_controller, write_controller
from hystctl.io.hdf5 import write_result
from hystctl.transducer import PAPER_TRANSDUCER, TransducerParameters


def test_paper_values() -> None:
    # Section 2.3, after (21): c = 7.8899e3, k = 6.4251e7, varsigma = 1.3724e-2.
    p = PAPER_TRANSDUCER
    assert (p.c, p.k, p.varsigma) == (7.8899e3, 6.4251e7, 1.3724e-2)


def test_state_space_matches_transfer_function() -> None:
    # Independent reference: scipy's freqs of varsigma / (s^2 + c s + k); the two
    # evaluate the same rational function, so agreement is to rounding (1e-12).
    p = PAPER_TRANSDUCER
    A, B, C, D = p.state_space()
    f = np.logspace(-1, 4, 50)
    w = 2 * np.pi * f
    _, ref = scipy.signal.freqs([p.varsigma], [1.0, p.c, p.k], worN=w)
    ss = np.array([(C @ np.linalg.solve(1j * wi * np.eye(2) - A, B) + D)[0, 0] for wi in w])
    np.testing.assert_allclose(ss, ref, rtol=1e-12)
    np.testing.assert_allclose(p.frequency_response(f), ref, rtol=1e-12)


def test_static_gain_and_stability() -> None:
    # DC gain of (21) is varsigma / k; -C A^-1 B must equal it (exact up to rounding).
    p = PAPER_TRANSDUCER
    A, B, C, D = p.state_space()
    assert (-C @ np.linalg.solve(A, B)).item() == pytest.approx(p.varsigma / p.k, rel=1e-12)
    assert np.all(np.linalg.eigvals(A).real < 0)


@pytest.mark.parametrize("field", ["damping", "stiffness", "gain"])
@pytest.mark.parametrize("value", [0.0, -1.0, float("inf")])
def test_bad_parameters_rejected(field: str, value: float) -> None:
    with pytest.raises(ConfigError, match=field):
        TransducerParameters(**{field: value})


def _controller() -> Controller:
    return Controller.from_matrices(
        A=np.array([[-1.0, 0.0], [1.0, -2.0]]),
        B=np.array([[1.0], [0.0]]),
        C=np.array([[0.0, 3.0]]),
        D=np.zeros((1, 1)),
        kind="hinf",
        gamma=1.5,
    )


def test_controller_roundtrip(tmp_path) -> None:
    k = _controller()
    path = write_result(tmp_path / "k.h5", {"controller": controller_tree(k)}, {}, None, "test")
    back = read_controller(path)
    assert back.kind == "hinf" and back.gamma == 1.5
    for name in "ABCD":
        np.testing.assert_array_equal(getattr(back, name), getattr(k, name))
    # K(s) = 3 / ((s + 1)(s + 2)); at s = 0 the gain is 1.5.
    assert back.frequency_response([0.0])[0, 0, 0].real == pytest.approx(1.5)


def test_read_controller_rejects_wrong_sizes(tmp_path) -> None:
    path = tmp_path / "bad.h5"
    with h5py.File(path, "w") as f:
        g = f.create_group("controller")
        k = _controller()
        write_controller(g, k)
        del g["B"], g["D"]
        g["B"] = np.ones((2, 2))
        g["D"] = np.zeros((1, 2))
    with pytest.raises(DataFormatError, match="2 input") as info:
        read_controller(path)
    assert "\n" not in str(info.value)


def test_read_controller_missing_group(tmp_path) -> None:
    path = tmp_path / "none.h5"
    with h5py.File(path, "w") as f:
        f.create_group("other")
    with pytest.raises(DataFormatError, match="no group 'controller'"):
        read_controller(path)
    with pytest.raises(DataFormatError, match="not found"):
        read_controller(tmp_path / "absent.h5")


def test_controller_validation() -> None:
    with pytest.raises(SynthesisError, match="kind"):
        Controller.from_matrices(A=np.zeros((1, 1)), B=np.zeros((1, 1)), C=np.zeros((1, 1)),
                                 D=np.zeros((1, 1)), kind="lqg", gamma=1.0)
    with pytest.raises(SynthesisError, match="rows"):
        Controller.from_matrices(A=np.zeros((2, 2)), B=np.zeros((1, 1)), C=np.zeros((1, 2)),
                                 D=np.zeros((1, 1)), kind="h2", gamma=1.0)
    with pytest.raises(SynthesisError, match="continuous-time"):
        Controller(control.ss([[-1.0]], [[1.0]], [[1.0]], [[0.0]], 1e-3), "h2", 1.0)
    with pytest.raises(SynthesisError, match="control.StateSpace"):
        Controller((np.zeros((1, 1)),) * 4, "h2", 1.0)


def test_read_controller_gives_a_python_control_system(tmp_path) -> None:
    # The controller that synth writes and simulate reads is python-control's StateSpace,
    # so a user's own python-control calls take it as it is.  References: python-control
    # itself (feedback, sample_system, frequency_response) against our routines; the
    # loop poles and the responses agree to rounding (1e-12 relative).
    k = _controller()
    path = write_result(tmp_path / "k.h5", {"controller": controller_tree(k)}, {}, None, "test")
    back = read_controller(path)
    assert isinstance(back.system, control.StateSpace) and back.system.isctime()
    f = np.array([0.1, 1.0, 10.0])
    ours = back.frequency_response(f)[:, 0, 0]
    np.testing.assert_allclose(control.frequency_response(back.system, 2 * np.pi * f).complex,
                               ours, rtol=1e-12)
    plant = plant_system(PAPER_TRANSDUCER)
    loop = control.feedback(plant * back.system, 1)
    np.testing.assert_allclose(np.sort_complex(loop.poles()),
                               np.sort_complex(np.linalg.eigvals(physical_loop(
                                   PAPER_TRANSDUCER, back).A)), rtol=1e-9)
    sampled = control.sample_system(back.system, 1e-4, "zoh")
    np.testing.assert_array_equal(sampled.A, zoh(back.system, 1e-4)[0])
