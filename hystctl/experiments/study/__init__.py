"""Studies beyond the paper (``hystctl study NAME``): one function per study, no file I/O.

* ``milling-50hz``: the real 3000 rpm (50 Hz) stroke, with W_r re-centred at 50 Hz
  (Section 3.2: "one would simply change the center point") and every case re-run, beside
  each design's |S| at the stroke and at 60 Hz and the weights' lower bound on |S|;
* ``mismatch``: case ii with the rod's hysteresis parameters perturbed around the
  inverse's (seeded Monte Carlo, uniform within +-spread);
* ``delta-h``: the speed-accuracy trade of Algorithm 1's Delta-H (Section 2.2),
  with the exact inverse, side by side with the inverse's cost per sample;
* ``bias``: sensitivity of the results to the bias field H_0 (Section 2.3 leaves it open);
* ``stroke``: every case and controller under each reading of the paper's reference
  "magnitude" 1e-4 m (peak-to-peak, the default, or amplitude), which decides pass / fail;
* ``scale-factor``: case iii with the scale factor kappa scaled about its chord slope, the
  bias point fixed (the bias study moves H_0 and, through the chord, kappa together);
* ``discrepancy``: the closed-loop consequence of a diagnosed extension: every case with
  the extended model as the rod and the base model's inverse (what trusting the base model
  gives), the extended model as both, and the base model as both (what it promises); at
  the 1 Hz stroke and, where the extension is rate dependent, at the 50 Hz stroke;
* ``round-trip``: a fitted model against the parameter set its data were generated from,
  with the fit's 95 % intervals propagated to the closed-loop peak error;
* ``robust``: a seeded search over the weights the paper leaves open, each candidate
  judged by the fraction of +-10 % mismatch draws that meet 2 um in case ii.
"""

# ruff: noqa: F401

from __future__ import annotations

# The package re-exports every name the module `study.py` had (``st.X``), imports included.
import dataclasses
import math
from collections.abc import Callable
from dataclasses import (
    dataclass,
    field,
)
from typing import Any

import numpy as np

from hystctl.control.analysis import response_at
from hystctl.control.analysis import sensitivity as loop_sensitivity
from hystctl.control.controller import (
    KINDS,
    Controller,
)
from hystctl.errors import (
    ConfigError,
    SimulationError,
)
from hystctl.experiments.names import STUDIES
from hystctl.experiments.simulate import (
    DESIGN_FOR_CASE,
    SimulateConfig,
    nominal_scale_factor,
    probe_peaks,
    run_checked_simulation,
    run_simulation,
    simulation_summary,
)
from hystctl.experiments.study.config import (
    PERTURBABLE,
    BiasStudy,
    DeltaHStudy,
    DiscrepancyStudy,
    MismatchStudy,
    RobustStudy,
    RoundTripStudy,
    ScaleFactorStudy,
    SpeedStudy,
    StrokeStudy,
    StudyConfig,
    StudyResult,
    _default_readings,
    _numbers,
)
from hystctl.experiments.study.discrepancy import (
    DISCREPANCY_WAYS,
    _discrepancy_group,
    _discrepancy_ways,
    _recovered,
    _static_part,
    discrepancy_frequencies,
    run_discrepancy,
)
from hystctl.experiments.study.robust import (
    DesignRun,
    _robust_designs,
    _robust_rows,
    _robust_summary,
    design_summary,
    robust_candidates,
    run_robust,
)
from hystctl.experiments.study.round_trip import (
    _round_trip_group,
    _round_trip_plan,
    run_round_trip,
)
from hystctl.experiments.study.runs import (
    _CONVERGENCE_COLS,
    FAILED_ROW,
    ROW_METRICS,
    TRACE_POINTS,
    StudyRun,
    _checked_rows,
    _convergence,
    _num,
    _result_row,
    _row,
    _rows_of,
    _run_in_order,
    _unchecked,
    _with,
    _without_no_tone,
    execute_run,
    in_process_runner,
    sensitivity,
    sensitivity_bound,
)
from hystctl.experiments.study.tracking import (
    _speed_linear,
    _speed_summary,
    perturbed_parameters,
    run_bias,
    run_delta_h,
    run_mismatch,
    run_scale_factor,
    run_speed,
    run_stroke,
)
from hystctl.fitting.hem import (
    hem_observable_parameters,
    hem_observables,
)
from hystctl.models.extensions import DynamicLoss
from hystctl.models.hem import HomogenizedEnergyModel
from hystctl.models.parameters import (
    HEMParameters,
    QuadratureSettings,
)
from hystctl.names import DESIGNS
from hystctl.plaindata import jsonable
from hystctl.runtime import (
    Runner,
    in_process,
)
from hystctl.simulation.closed_loop import (
    CASES,
    ClosedLoopResult,
    TrackingTrace,
    inverse_cost,
)
from hystctl.simulation.ensemble import (
    PASS,
    UNDETERMINED,
)
