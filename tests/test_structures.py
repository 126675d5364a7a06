"""Controller structures (issue 13): ``1dof``, ``feedforward`` (plant-inverse feedforward
of the known reference through the inverse filter, plus the same feedback) and ``2dof``
(a synthesized two-input K on r and y_measured).

References: the exact ZOH plant (scipy's matrix exponential, independent of the
loop's kernel) for the feedforward alone, and python-control's sampled closed loop
built from the controller file alone for the whole linear loop (case i).
"""

from __future__ import annotations

import json
from pathlib import Path

import control
import numpy as np
import pytest
import scipy.linalg

from hystctl.cli import main
from hystctl.control.controller import Controller
from hystctl.control.feedforward import PlantInverseFeedforward
from hystctl.control.plant import plant_system
from hystctl.io.controller import controller_tree, read_controller
from hystctl.io.hdf5 import write_result
from hystctl.simulation.closed_loop import SensorNoise, simulate
from hystctl.simulation.reference import ReferenceTrajectory
from hystctl.transducer import PAPER_TRANSDUCER
from tests.test_cli_simulate import write_config
from tests.test_closed_loop import MODEL, PLANT, pi_controller
from tests.test_hostile_input import one_line_exit_2

FF = PlantInverseFeedforward.of(PAPER_TRANSDUCER)
#: The 3000 rpm stroke, shortened: 0.1 s hold, 10 milling periods.
FAST = ReferenceTrajectory(ramp_start=0.01, ramp_end=0.05, milling_start=0.1, end_time=0.3,
                           stroke_frequency=50.0)
DT = 1.0 / 20_000.0


def _pi_feedforward(kind: str = "h2") -> Controller:
    pi = pi_controller()
    return Controller.from_matrices(pi.A, pi.B, pi.C, pi.D, kind, 1.0,
                                    structure="feedforward", feedforward=FF)


def test_the_feedforward_alone_makes_the_nominal_plant_follow_the_stroke() -> None:
    # Reference: (21) advanced exactly over each sample with u_ff held (ZOH by the
    # matrix exponential).  Over the milling phase the open-loop plant follows the
    # 50 Hz stroke to well below the tolerance: 1e-3 of its 1e-4 m span here (the
    # remainder is the central differences' O(dt^2) and the half-sample alignment).
    t = np.arange(int(FAST.end_time / DT) + 1) * DT
    u = FF.signal(FAST, t, DT)
    A, B, C = PLANT.A, PLANT.B, PLANT.C
    M = scipy.linalg.expm(np.block([[A, B], [np.zeros((1, 3))]]) * DT)
    ad, bd = M[:2, :2], M[:2, 2:]
    x, y = np.zeros((2, 1)), np.empty(t.size)
    for k in range(t.size):
        y[k] = (C @ x)[0, 0]
        x = ad @ x + bd * u[k]
    milling = t >= FAST.milling_start + FAST.period
    assert np.max(np.abs(y[milling] - FAST(t[milling]))) < 1e-3 * FAST.stroke


def test_feedforward_loop_matches_python_control_built_from_the_file(tmp_path: Path) -> None:
    # The controller file alone: K's matrices sampled by python-control (ZOH), the plant
    # (21) sampled the same way, the loop closed with control.feedback, driven by r, the
    # sensor tone and the file's feedforward; against the compiled loop's case i.
    path = tmp_path / "ff.h5"
    write_result(path, {"controller": controller_tree(_pi_feedforward())}, {}, None, "test")
    ctrl = read_controller(path)
    assert ctrl.structure == "feedforward" and ctrl.feedforward == FF
    noise = SensorNoise()
    res = simulate("case-i", ctrl.system, PLANT, MODEL, FAST, noise,
                   feedforward=lambda t, dt: ctrl.feedforward.signal(FAST, t, dt))
    kd = control.sample_system(ctrl.system, DT, method="zoh")
    pd = control.sample_system(plant_system(PAPER_TRANSDUCER), DT, method="zoh")
    k = control.ss(kd.A, kd.B, kd.C, kd.D, DT, inputs="e", outputs="u_fb", name="K")
    p = control.ss(pd.A, pd.B, pd.C, pd.D, DT, inputs="v", outputs="y", name="P")
    # e = (r - s) - y, v = u_fb + u_ff: inputs (r - s, u_ff) -> y
    loop = control.interconnect(
        [k, p, control.summing_junction(["r_s", "-y"], "e", dt=DT),
         control.summing_junction(["u_fb", "u_ff"], "v", dt=DT)],
        inplist=["r_s", "u_ff"], outlist=["y"])
    t = res.t
    forced = control.forced_response(loop, T=t, U=np.vstack([FAST(t) - noise(t),
                                                             ctrl.feedforward.signal(FAST, t,
                                                                                     DT)]))
    np.testing.assert_allclose(np.ravel(forced.outputs), res.y, rtol=0,
                               atol=1e-9 * FAST.stroke)


def test_feedforward_takes_the_stroke_off_the_feedback() -> None:
    # Same PI feedback, case i, 50 Hz stroke: without the feedforward the error is the
    # feedback's |S(50 Hz)| times the stroke; with it, only the tone's part remains.
    fb = simulate("case-i", pi_controller(), PLANT, MODEL, FAST)
    ctrl = _pi_feedforward()
    ff = simulate("case-i", ctrl.system, PLANT, MODEL, FAST,
                  feedforward=lambda t, dt: FF.signal(FAST, t, dt))
    assert fb.metrics.max_error_um > 10.0
    assert ff.metrics.max_error_um < 0.2 * fb.metrics.max_error_um


def test_controller_files_say_their_structure(tmp_path: Path) -> None:
    one = tmp_path / "one.h5"
    pi = pi_controller()
    write_result(one, {"controller": controller_tree(
        Controller.from_matrices(pi.A, pi.B, pi.C, pi.D, "h2", 1.0))}, {}, None, "test")
    assert read_controller(one).structure == "1dof"
    assert read_controller(one).inputs == ("e = r - y_measured [m]",)
    # a file written before the structure existed reads as 1dof
    old = tmp_path / "old.h5"
    tree = controller_tree(Controller.from_matrices(pi.A, pi.B, pi.C, pi.D, "h2", 1.0))
    for key in ("structure", "inputs"):
        del tree["@attrs"][key]
    write_result(old, {"controller": tree}, {}, None, "test")
    assert read_controller(old).structure == "1dof"


def _bad_structure(tmp_path: Path, name: str, structure: str, drop_group: bool = False,
                   inputs: int = 1) -> Path:
    ctrl = _pi_feedforward()
    tree = controller_tree(ctrl)
    tree["@attrs"]["structure"] = structure
    if drop_group:
        del tree["feedforward"]
    if inputs == 2:
        tree["B"] = np.hstack([tree["B"], tree["B"]])
        tree["D"] = np.hstack([tree["D"], -tree["D"]])
    path = tmp_path / name
    write_result(path, {"controller": tree}, {}, None, "test")
    return path


def test_bad_structures_are_one_line_exit_2(tmp_path: Path, capsys) -> None:
    cfg = write_config(tmp_path)
    cases = [
        (_bad_structure(tmp_path, "narrow.h5", "2dof"), "expected 2 inputs (r, y_measured"),
        (_bad_structure(tmp_path, "odd.h5", "3dof"), "structure '3dof' is unknown"),
        (_bad_structure(tmp_path, "bare.h5", "feedforward", drop_group=True),
         "without its group 'controller/feedforward'"),
        (_bad_structure(tmp_path, "wide.h5", "1dof", inputs=2),
         "a two-input K needs structure 2dof"),
    ]
    for path, needle in cases:
        err = one_line_exit_2(capsys, ["simulate", "case-ii", str(cfg), "--controller-file",
                                       str(path), "--out", str(tmp_path / "o.h5")])
        assert needle in err and str(path) in err, err
    for value, needle in (("bogus", "--structure 'bogus'"),):
        err = one_line_exit_2(capsys, ["synth", "--h2", "--structure", value,
                                       "--out", str(tmp_path / "s.h5")])
        assert needle in err


@pytest.mark.slow
def test_synth_writes_a_feedforward_controller_that_simulate_runs_at_50hz(
        tmp_path: Path, capsys) -> None:
    out = tmp_path / "synth-h2-ii.h5"
    assert main(["synth", "--h2", "configs/synth.yaml", "--structure", "feedforward",
                 "--out", str(out), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["structure"] == "feedforward" and len(summary["inputs"]) == 2
    assert main(["simulate", "case-i", "configs/simulate-50hz.yaml", "--controllers",
                 str(tmp_path), "--out", str(tmp_path / "sim.h5"), "--json"]) == 0
    sim = json.loads(capsys.readouterr().out)
    assert sim["meets_tolerance"] and sim["converged"]


def _pi_2dof() -> Controller:
    # a two-input K built on the PI: its feedback part -K_y is the PI, its reference part
    # K_r + K_y = (A, B / 2, C, 0.3 D + 1e5) a filter of its own
    pi = pi_controller()
    B = np.hstack([1.5 * pi.B, -pi.B])
    D = np.hstack([1.3 * pi.D + 1.0e5, -pi.D])
    return Controller.from_joint(pi.A, B, pi.C, D, "hinf", 2.0)


def test_a_2dof_file_holds_the_two_input_k_and_splits_it_exactly(tmp_path: Path) -> None:
    path = tmp_path / "two.h5"
    ctrl = _pi_2dof()
    write_result(path, {"controller": controller_tree(ctrl)}, {}, None, "test")
    back = read_controller(path)
    assert back.structure == "2dof" and back.inputs == ("r [m]", "y_measured [m]")
    for a, b in zip(back.joint(), ctrl.joint(), strict=True):
        np.testing.assert_array_equal(a, b)
    # u = K_fb (r - y) + K_f r is u = K_r r + K_y y at every frequency
    f = np.array([1.0, 50.0, 60.0, 1e3])
    joint = control.ss(*back.joint())
    kj = np.array([joint(2j * np.pi * x) for x in f])[:, 0, :]
    kfb = np.array([back.system(2j * np.pi * x) for x in f]).reshape(-1)
    kf = np.array([back.reference(2j * np.pi * x) for x in f]).reshape(-1)
    np.testing.assert_allclose(kj[:, 0], kfb + kf, rtol=1e-12)
    np.testing.assert_allclose(kj[:, 1], -kfb, rtol=1e-12)


def test_2dof_loop_matches_python_control_built_from_the_file(tmp_path: Path) -> None:
    # The file's two-input K rewritten by hand on the inputs (e, r one sample ahead)
    # (python-control: one ZOH-sampled system, e = r - y_measured), the plant sampled the
    # same way, closed with control.interconnect; against the compiled loop's case i with
    # the tone.  The PI's integrator is the shared state both inputs drive.
    path = tmp_path / "two.h5"
    write_result(path, {"controller": controller_tree(_pi_2dof())}, {}, None, "test")
    ctrl = read_controller(path)
    A, B, C, D = ctrl.joint()
    noise = SensorNoise()
    res = simulate("case-i", ctrl.system, PLANT, MODEL, FAST, noise,
                   reference_part=ctrl.reference)
    # u = K_r r + K_y y = -K_y (r - y) + (K_r + K_y) r: inputs (e, r)
    kd = control.sample_system(control.ss(A, np.hstack([-B[:, 1:], B[:, :1] + B[:, 1:]]), C,
                                          np.hstack([-D[:, 1:], D[:, :1] + D[:, 1:]])),
                               DT, method="zoh")
    pd = control.sample_system(plant_system(PAPER_TRANSDUCER), DT, method="zoh")
    k = control.ss(kd.A, kd.B, kd.C, kd.D, DT, inputs=["e", "r_next"], outputs="u",
                   name="K")
    p = control.ss(pd.A, pd.B, pd.C, pd.D, DT, inputs="u", outputs="y", name="P")
    loop = control.interconnect(
        [k, p, control.summing_junction(["r_s", "-y"], "e", dt=DT)],
        inplist=["r_s", "r_next"], outlist=["y"])
    t = res.t
    forced = control.forced_response(loop, T=t, U=np.vstack([FAST(t) - noise(t),
                                                             FAST(t + DT)]))
    np.testing.assert_allclose(np.ravel(forced.outputs), res.y, rtol=0,
                               atol=1e-9 * FAST.stroke)


def test_an_open_loop_unstable_2dof_k_runs_on_one_state() -> None:
    # K with an unstable mode (the PI's integrator moved to +5 1/s) is stabilized by the
    # loop through its shared state: its part on r alone, run as a separate filter, would
    # diverge.  The loop with the feedback part alone and the same K on one state agree
    # in stability: both stable.
    pi = pi_controller()
    A = pi.A + 5.0
    ctrl = Controller.from_joint(A, np.hstack([1.5 * pi.B, -pi.B]), pi.C,
                                 np.hstack([1.3 * pi.D + 1.0e5, -pi.D]), "h2", 1.0)
    assert np.max(np.linalg.eigvals(ctrl.A).real) > 0
    res = simulate("case-i", ctrl.system, PLANT, MODEL, FAST, reference_part=ctrl.reference)
    assert not res.metrics.unstable


@pytest.mark.slow
def test_synthesized_2dof_designs_are_checked_like_the_1dof_ones(tmp_path: Path,
                                                                 capsys) -> None:
    # configs/synth-2dof-50hz.yaml, both kinds: the file's K closes a stable loop with
    # the plant (python-control, from the file alone); the H-infinity design's weighted
    # closed loop, rebuilt from the file's K and the config, has ||T||_inf <= gamma
    # (python-control's norm; 1e-6 relative for the norm's own tolerance); and the
    # 50 Hz case i run meets 2 um, converged.
    from hystctl.control.twodof import build_two_dof_plant, design_two_dof_weights
    from hystctl.experiments.synth import SynthConfig
    from hystctl.io.config import load_config

    cfg = load_config(SynthConfig, Path("configs/synth-2dof-50hz.yaml"))
    plant = build_two_dof_plant(cfg.transducer,
                                design_two_dof_weights(cfg.weights, cfg.two_dof, "ii"),
                                cfg.two_dof).physical_system()
    for kind in ("h2", "hinf"):
        out = tmp_path / f"synth-{kind}-ii.h5"
        assert main(["synth", f"--{kind}", "configs/synth-2dof-50hz.yaml", "--structure",
                     "2dof", "--out", str(out), "--json"]) == 0
        summary = json.loads(capsys.readouterr().out)
        assert summary["structure"] == "2dof" and len(summary["inputs"]) == 2
        ctrl = read_controller(out)
        loop = control.feedback(control.ss(*ctrl.joint())[0, 1] * -1,
                                plant_system(PAPER_TRANSDUCER), sign=-1)
        assert np.max(np.linalg.eigvals(loop.A).real) < 0
        cl = plant.lft(control.ss(*ctrl.joint()), 1, 2)
        assert np.max(np.linalg.eigvals(cl.A).real) < 0
        if kind == "hinf":
            assert control.norm(cl, p="inf") <= ctrl.gamma * (1 + 1e-6)
    assert main(["simulate", "case-i", "configs/simulate-50hz.yaml", "--controllers",
                 str(tmp_path), "--out", str(tmp_path / "sim.h5"), "--json"]) == 0
    sim = json.loads(capsys.readouterr().out)
    assert sim["meets_tolerance"] and sim["converged"]


def test_a_riccati_reordering_failure_is_a_synthesis_error_or_a_design() -> None:
    # With W_e's pole at 0.1 rad/s LAPACK's ordered Schur form of the 2-DOF Hamiltonian
    # fails to sort ("leading eigenvalues do not satisfy sort condition", measured
    # 2026-12-17); the solver then takes the stable subspace from the matrix sign
    # function, so the run ends in a design or a one-line SynthesisError, never in
    # LAPACK's exception.
    from hystctl.errors import SynthesisError
    from hystctl.experiments.synth import SynthConfig, run_synth, vary
    from hystctl.io.config import load_config

    cfg = vary(load_config(SynthConfig, Path("configs/synth-2dof-50hz.yaml")),
               "two_dof.error_pole", 0.1)
    try:
        result = run_synth(vary(cfg, "analysis.points", 200), "hinf", "ii", structure="2dof")
    except SynthesisError as exc:
        assert "\n" not in str(exc)
    else:
        assert result.analysis.stable


@pytest.mark.parametrize("section,needle", [
    ({"error_gain": -1.0}, "two_dof.error_gain = -1.0 must be a positive"),
    ({"stroke_harmonics": 0}, "two_dof.stroke_harmonics = 0 must be an integer"),
    ({"stroke_disturbance_gain": -5.0}, "two_dof.stroke_disturbance_gain = -5.0 must be >= 0"),
    ({"tone_gian": 1e-6}, "tone_gian"),
])
def test_bad_two_dof_weights_are_one_line_exit_2(tmp_path: Path, capsys, section,
                                                 needle) -> None:
    import yaml

    cfg = tmp_path / "s.yaml"
    cfg.write_text(yaml.safe_dump({"two_dof": section}))
    err = one_line_exit_2(capsys, ["synth", "--h2", str(cfg), "--structure", "2dof",
                                   "--out", str(tmp_path / "s.h5")])
    assert needle in err and str(cfg) in err, err
    assert not (tmp_path / "s.h5").exists()


def test_the_stroke_disturbance_weight_puts_gain_at_the_stroke() -> None:
    # W_ds (a resonance at 50 Hz on the plant input) is an internal model of the periodic
    # inversion error: the feedback's |S(50 Hz)| drops from about 1 (the shipped design,
    # which notches the 60 Hz tone) to below 0.1.  Measured 2026-12-17 (docs/simulation.md):
    # 0.96 and 0.04; the bounds 0.9 and 0.1 leave room for round-off in the synthesis and
    # fail if the weight stops acting (|S| near 1) or the notch wins.
    from hystctl.control.analysis import sensitivities
    from hystctl.experiments.synth import SynthConfig, run_synth, vary
    from hystctl.io.config import load_config

    cfg = vary(load_config(SynthConfig, Path("configs/synth-2dof-50hz.yaml")),
               "analysis.points", 200)
    f = np.array([50.0])
    plain = run_synth(cfg, "h2", "ii", structure="2dof").synthesis.controller
    im = vary(vary(cfg, "two_dof.stroke_disturbance_gain", 1e5),
              "two_dof.stroke_disturbance_damping", 0.002)
    ctrl = run_synth(im, "h2", "ii", structure="2dof").synthesis.controller
    assert abs(sensitivities(cfg.transducer, plain, f)[0][0]) > 0.9
    assert abs(sensitivities(cfg.transducer, ctrl, f)[0][0]) < 0.1
