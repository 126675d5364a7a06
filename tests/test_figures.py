"""Figures that state what they measure: the metric and its window in the title, the
window shaded, the tolerance band labelled, no empty panel, a unit on every numeric axis
and x tick labels that do not overlap.

Each figure is drawn from small hand-made inputs (a sine error, a few residuals), so
these tests are cheap; every figure is checked by :func:`check_figure` when it is saved.
"""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import matplotlib
import numpy as np
import pytest

matplotlib.use("Agg")
from matplotlib.figure import Figure  # noqa: E402

from hystctl.simulation.closed_loop import TrackingTrace  # noqa: E402

#: Axis labels of categorical axes (their ticks are names, not numbers: no unit).
CATEGORICAL = ("data file", "cause", "case and controller")


def _empty(ax) -> bool:
    return not (ax.lines or ax.collections or ax.patches or ax.images or ax.texts)


def _overlap(labels) -> bool:
    boxes = [t.get_window_extent() for t in labels if t.get_visible() and t.get_text()]
    return any(a.overlaps(b) for a, b in zip(boxes, boxes[1:], strict=False))


def check_figure(fig: Figure) -> None:
    """Every panel has something in it; a numeric axis has a [unit]; ticks are apart."""
    fig.canvas.draw()
    for ax in fig.axes:
        if not ax.get_visible():
            continue
        assert not _empty(ax), f"empty panel {ax.get_title()!r}"
        if not ax.axison:
            assert ax.texts, "a panel without axes holds text"
            continue
        for axis in (ax.xaxis, ax.yaxis):
            label, ticks = axis.get_label_text(), axis.get_ticklabels()
            assert "without time" not in label
            if label in CATEGORICAL or not axis.get_visible() or not any(
                    t.get_visible() and t.get_text() for t in ticks):
                continue  # names as ticks, or an axis shared with another panel
            assert "[" in label and "]" in label, f"no unit in axis label {label!r}"
        assert not _overlap(ax.get_xticklabels()), f"x tick labels overlap in {ax.get_title()}"


@pytest.fixture
def saved(monkeypatch: pytest.MonkeyPatch) -> list[Figure]:
    """Every figure saved during the test, each checked by check_figure (the file
    written empty)."""
    figures: list[Figure] = []

    def savefig(self: Figure, target, *args, **kwargs) -> None:
        check_figure(self)  # drawn once, at the screen's dpi; no PNG is encoded
        figures.append(self)
        Path(target).write_bytes(b"")


    monkeypatch.setattr(Figure, "savefig", savefig)
    return figures


def _x_extent(patch) -> tuple[float, float]:
    """The x range of an axvspan: a Rectangle (matplotlib >= 3.9) or a Polygon."""
    if hasattr(patch, "get_width"):
        return patch.get_x(), patch.get_x() + patch.get_width()
    xs = np.asarray(patch.get_xy())[:, 0]
    return float(xs.min()), float(xs.max())


def _trace() -> TrackingTrace:
    """4 s at 1 kHz: r the Figure 1b shape, e a 3 um transient at 1 s and 1 um after."""
    t = np.arange(0.0, 4.0, 1e-3)
    r = 5e-5 + 5e-5 * np.sin(2 * np.pi * t) * (t > 1.0)
    e = 1e-6 * np.sin(2 * np.pi * 7 * t) + 3e-6 * np.exp(-((t - 1.02) / 0.01) ** 2)
    return TrackingTrace(t, r, r - e, e, 2.0, 1.0, 0.7, False)


def test_the_tracking_figure_names_its_metric_window_and_band(saved, tmp_path: Path) -> None:
    from hystctl.figures.simulation import tracking_figure

    tracking_figure(_trace(), tmp_path / "t.png", "case-ii, H2, 50 Hz stroke", (2.0, 4.0))
    fig = saved[-1]
    top, error = fig.axes
    assert "50 Hz" in top.get_title()
    # the metric, its value (TrackingTrace's max_error_um = 1.0) and its window
    assert error.get_title() == ("milling peak |r - y| 1.00 um, RMS 0.70 um over t = 2-4 s "
                                 "(shaded)")
    labels = [t.get_text() for t in error.get_legend().get_texts()]
    assert "tolerance band +-2 um" in labels and "metric window t = 2-4 s" in labels
    # the window is shaded: a patch spanning x = 2..4 s
    spans = [p for p in error.patches if p.get_label().startswith("metric window")]
    assert spans and np.allclose(_x_extent(spans[0]), [2.0, 4.0])


def test_an_unstable_run_says_so_instead_of_a_peak(saved, tmp_path: Path) -> None:
    from hystctl.figures.simulation import tracking_title

    tr = _trace()
    unstable = TrackingTrace(tr.t, tr.r, tr.y, tr.e, 2.0, np.nan, np.nan, True)
    assert tracking_title(unstable, (2.0, 4.0)).startswith("UNSTABLE")


def test_the_sweep_axes_carry_the_config_units(saved, tmp_path: Path) -> None:
    from hystctl.cli.batch import _figures
    from hystctl.runs import DONE

    runs = [{"status": DONE, "loop.bias_field": h, "max_error_um": 1.0 + h * 1e-4,
             "rms_error_um": 0.5} for h in (0.0, 1e4, 2e4)]
    _figures(tmp_path, "simulate", runs, ["loop.bias_field"])
    (fig,) = saved
    # the unit from SimulateConfig's docstring: LoopSettings.bias_field [A/m]
    assert {ax.get_xlabel() for ax in fig.axes} == {"loop.bias_field [A/m]"}
    assert [ax.get_ylabel() for ax in fig.axes] == ["milling peak |r - y| [um]",
                                                    "milling RMS error [um]"]


def _experiment(name: str, amplitude: float, strain: bool) -> SimpleNamespace:
    h = amplitude * np.sin(np.linspace(0, 2 * np.pi, 400))
    m = 5e5 * np.tanh(h / 3e4)
    return SimpleNamespace(name=name, field=h, magnetization=m,
                           strain=1e-3 * (m / 5e5) ** 2 if strain else None)


def test_the_fit_figure_in_ka_per_m_with_apart_ticks_and_its_rmse(saved,
                                                                    tmp_path: Path) -> None:
    """The 80 kA/m loop of configs/fit.yaml's synthetic set: in A/m its x ticks
    (-80000 ... 80000) overlapped."""
    from hystctl.figures.fit import plot_fit
    from hystctl.fitting.least_squares import RMSE

    fit, val = _experiment("high", 8e4, True), _experiment("moderate", 3e4, True)
    result = SimpleNamespace(
        fit_experiments=[fit], validate_experiments=[val],
        fit_curves=[(fit.magnetization, fit.strain)], validate_curves=[(val.magnetization,
                                                                       val.strain)],
        fit_rmse={"M": RMSE(3100.0, 0.31), "strain": RMSE(2e-6, 0.2)},
        validate_rmse={"M": RMSE(4200.0, 0.6)})
    plot_fit(result, tmp_path / "fit.png")
    fig = saved[-1]
    assert fig.axes[0].get_xlabel() == "H [kA/m]"
    assert fig.axes[0].get_title() == "M-H, fit: RMSE 3.1 kA/m (0.31 %), all 400 samples"
    assert "no RMSE" in fig.axes[3].get_title()  # validation strain: none was computed


def _diagnosis(timed: bool) -> SimpleNamespace:
    """A diagnosis of two untimed loops without strain (as the measured ferrite's)."""
    files = {}
    for k, amp in enumerate((40.0, 80.0)):
        h = amp * np.sin(np.linspace(0, 4 * np.pi, 300))
        d = {"H": h, "residual_M": 500.0 * np.cos(h / amp * 3 + k)}
        if timed:
            d["t"] = np.linspace(0, 2, 300)
        files[f"loop_{k}.csv"] = d
    cand = [SimpleNamespace(cause=c, status=s, fingerprint=f, fingerprint_after=None,
                            static_base="parametric")
            for c, s, f in (("rate_dependence", "untestable", None),
                            ("sensor_offset", "rejected", 0.4))]
    return SimpleNamespace(
        cause="none", candidates=cand, also=[], static_base="parametric", holdout=[],
        model_free=None, experiments=[],
        fingerprints={"files": files, "untestable": {
            "rate_dependence": "needs time stamps (a t column) in every file"}})


def test_the_fingerprints_figure_draws_no_empty_panel(saved, tmp_path: Path) -> None:
    from hystctl.figures.diagnosis import _fingerprints_figure

    result = _diagnosis(timed=False)
    _fingerprints_figure(result, tmp_path / "fp.png")
    fig = saved[-1]
    # mean residual per file, fingerprint statistics and the verdict: 3 panels, not 9
    assert [ax.get_title() for ax in fig.axes] == [
        "sensor_offset: mean residual per file", "fingerprints, base vs refitted extension",
        "verdict"]
    text = " ".join(fig.axes[-1].texts[0].get_text().split())
    assert "needs time stamps (a t column) in every file" in text  # the untestable reason
    assert "strain residual vs M: no strain column" in text


def test_the_residual_axis_says_time_or_sample(saved, tmp_path: Path) -> None:
    """Untimed files (the measured ferrite's) by sample index, in [-]; timed ones in s."""
    from hystctl.figures.diagnosis import _residuals_figure

    _residuals_figure(_diagnosis(timed=False), tmp_path / "res.png")
    assert saved[-1].axes[0].get_xlabel() == "sample, files one after another [-]"
    _residuals_figure(_diagnosis(timed=True), tmp_path / "res-t.png")
    assert saved[-1].axes[0].get_xlabel() == "time, files one after another [s]"


def test_an_ensemble_run_says_the_figure_shows_one_member() -> None:
    """The case iii H-inf run of make all: member 0's peak was 4.95 um in the title while
    the verdict is its 32-member ensemble's (median 7.82 um, 4.45-12.89 um)."""
    from hystctl.cli.simulate import ensemble_note

    ens = SimpleNamespace(stats=lambda: {"n": 32, "median": 7.82, "min": 4.45, "max": 12.89},
                          verdict="fail")
    assert ensemble_note(ens) == ("\nshown: member 0 of 32; the ensemble's peak: median "
                                  "7.82 um (4.45-12.89 um) -> fail")
    assert ensemble_note(None) == ""


def _study_figures() -> list[tuple[str, object]]:
    """(name, draw(path)) of every study figure, on two or three made-up rows each."""
    from hystctl.figures import simulation as f

    def row(**kw):
        return {"max_error_um": 1.5, **kw}

    g = {"case": "case-ii", "controller": "h2", "stroke_frequency_hz": 1.0,
         "trusting_max_error_um": 2.0, "after_max_error_um": 1.6,
         "promised_max_error_um": 1.5, "fit_max_error_um": 1.6, "uncertainty_um": 0.1,
         "truth_max_error_um": 1.5}
    return [
        ("mismatch", lambda p: f.mismatch_figure([row(), row(max_error_um=2.5)], 2.0, 1.7,
                                                 p, "t")),
        ("delta-h", lambda p: f.delta_h_figure(
            [row(inverse="algorithm1", field_step_A_per_m=s, evaluations_per_sample=9.0 / s)
             for s in (2.0, 50.0)] + [row(inverse="exact", evaluations_per_sample=1.0)],
            p, "t")),
        ("bias", lambda p: f.bias_figure([row(case="case-ii", bias_field_A_per_m=h)
                                          for h in (0.0, 1e4)], 2.0, p, "t")),
        ("stroke", lambda p: f.stroke_figure([row(case="case-ii", controller="h2",
                                                  reading=r) for r in ("a", "b")],
                                             2.0, p, "t")),
        ("scale-factor", lambda p: f.scale_factor_figure(
            [row(controller="h2", factor=x) for x in (0.9, 1.1)], 2.0, p, "t")),
        ("robust", lambda p: f.robust_figure(
            [{"controller": "h2", "candidate": k, "nominal_case_ii_um": 1.0 + k,
              "fraction_meeting_tolerance": 0.5} for k in (0, 1)], p, "t")),
        ("discrepancy", lambda p: f.discrepancy_figure([g], 2.0, p, "t")),
        ("round-trip", lambda p: f.round_trip_figure([g], p, "t")),
    ]


@pytest.mark.parametrize("index", range(8), ids=[n for n, _ in _study_figures()])
def test_every_study_figure_has_its_units(saved, tmp_path: Path, index: int) -> None:
    """check_figure on each study figure: no empty panel, a unit on every numeric axis."""
    name, draw = _study_figures()[index]
    draw(tmp_path / f"{name}.png")
    assert len(saved) == 1
