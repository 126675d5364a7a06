"""The two-degree-of-freedom generalized plant: the controller reads r and y separately.

The paper's plant (22) hands the controller one signal, e = r - y_measured, so the same
K must both follow the reference and ignore the sensor noise: at the 3000 rpm stroke
(50 Hz) beside the 60 Hz sensor tone that is impossible (``hystctl study milling-50hz``).
Here the measurement is the pair (r, y_measured), and the tracking error the cost weighs
is the *true* one, against a reference model W_ref:

.. math::
    y &= P (u + W_d d), \\qquad r = W_r \\bar r + W_h r_h, \\\\
    \\hat e &= W_e (W_{ref} r - y), \\qquad \\hat u = W_u u, \\\\
    m &= (r + \\epsilon_r n_r,\\; y + W_n n + W_s s).

w = (r_bar, d, n, s, n_r, r_h) and u; z = (e_hat, u_hat); the controller is u = K_r r + K_y
y_measured.  The sensor tone s is in the measurement but not in e_hat, so the cost asks
|T(60 Hz)| small where W_s is large (the known tone, built into the weights), while
K_r makes y follow W_ref r where W_e W_r is large (the stroke), with no |S| small there.

Choices (config section ``two_dof``, :class:`TwoDofWeights`):

* W_h: the reference is a 50 Hz stroke about a hold position reached by a ramp, so
  besides W_r (the stroke band) the reference weight has a low-pass part W_h (gain the
  hold position, 50 um, corner 1 Hz); without it K_r ignores the hold;
* W_ref = 1: the ideal response to r is r itself (any lag of a reference model is
  tracking error at 50 Hz: a 2 kHz first-order W_ref alone costs 1.3 um of the 50 um
  stroke amplitude);
* W_e = gain / (s + pole) with a pole of 1 rad/s, not the paper's 1e-8: here W_e is
  driven by the plant's states, not by the measurement, so its state is not the
  structural filter state of (22), and a pole that close to the axis would make the
  filter Riccati equation (A5) singular;
* epsilon_r > 0: r is measured exactly in the loop, but D21 needs full row rank (A3);
  a 1e-8 m (10 nm) reference noise is far below every other signal;
* W_s with the gain of the tone the loop must reject (5 um in Section 4's simulation),
  not the 1-DOF design's 0.5 um.

The plant is scaled as (23) (u = u_scale u_s, each measurement by the norm of its row
of D21, so D21 D21^T = I), and every other part of the machinery (the assumption
report, Theorems 1 and 2, the gamma bisection, the verification) is the 1-DOF one.
The controller splits exactly into a feedback part on e = r - y_measured and a part on
the known reference with the same A and C
(:meth:`~hystctl.control.controller.Controller.from_joint`); the loop runs both on one
state and reads r one control sample ahead (:func:`hystctl.simulation.closed_loop.simulate`).
An optional resonant weight W_ds on an input disturbance at the stroke frequency (off by
default) puts an internal model of the periodic inversion error into K.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla

from hystctl.control.plant import GeneralizedPlant, plant_system
from hystctl.control.statespace import ss
from hystctl.control.weights import WeightsConfig, WeightSet, design_weights
from hystctl.errors import ConfigError, SynthesisError
from hystctl.transducer import TransducerParameters


@dataclass(frozen=True)
class TwoDofWeights:
    """The weights of the 2-DOF design that differ from the 1-DOF ones (section ``two_dof``).

    Attributes
    ----------
    error_gain : float
        W_e gain: W_e = error_gain / (s + error_pole) on W_ref r - y [1/(m s)].
    error_pole : float
        W_e pole [1/s].
    tone_gain : float
        W_s gain of the 2-DOF design (the band-pass of ``weights.sensor_tone`` scaled
        to it): the amplitude of the sensor tone to reject [m].
    reference_noise : float
        epsilon_r: noise on the measured reference, for A3 [m].
    control : float
        W_u of the 2-DOF design [1 per A/m].
    hold_gain : float
        Gain of W_h, the slow part of the reference (the ramp and the hold position the
        stroke is centred on): r = W_r r_bar + W_h r_h [m].
    hold_cutoff : float
        W_h = hold_gain / (s / (2 pi hold_cutoff) + 1) [Hz].
    stroke_disturbance_gain : float
        Peak of W_ds, a resonant weight on an input disturbance at the stroke frequency
        (the inversion error of a mismatched rod is periodic with the stroke): an
        internal model of it in K; 0 leaves it out [A/m].
    stroke_frequency : float
        W_ds centre [Hz].
    stroke_disturbance_damping : float
        W_ds = gain 2 zeta w s / (s^2 + 2 zeta w s + w^2), zeta this [1].
    stroke_harmonics : int
        W_ds has one such resonance at each of the first this many harmonics of the
        stroke frequency, in parallel (the inversion error of a periodic stroke is
        periodic) [-].
    """

    error_gain: float = 6.0e7
    error_pole: float = 1.0
    tone_gain: float = 5.0e-6
    reference_noise: float = 1.0e-8
    control: float = 5.0e-6
    hold_gain: float = 5.0e-5
    hold_cutoff: float = 1.0
    stroke_disturbance_gain: float = 0.0
    stroke_frequency: float = 50.0
    stroke_disturbance_damping: float = 0.01
    stroke_harmonics: int = 1

    def __post_init__(self) -> None:
        for name in ("error_gain", "error_pole", "tone_gain", "reference_noise", "control",
                     "hold_gain", "hold_cutoff", "stroke_frequency",
                     "stroke_disturbance_damping"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ConfigError(f"two_dof.{name} = {value!r} must be a positive finite "
                                  "number")
        if not (isinstance(self.stroke_harmonics, int) and 1 <= self.stroke_harmonics <= 8):
            raise ConfigError(f"two_dof.stroke_harmonics = {self.stroke_harmonics!r} must be "
                              "an integer from 1 to 8")
        g = self.stroke_disturbance_gain
        if not (isinstance(g, (int, float)) and math.isfinite(g) and g >= 0):
            raise ConfigError(f"two_dof.stroke_disturbance_gain = {g!r} must be >= 0 "
                              "(0: no stroke disturbance weight)")


#: What the 2-DOF plant's exogenous inputs are, in order.
INPUTS = ("r_bar", "d", "n", "s", "n_r", "r_h", "d_s")


def design_two_dof_weights(config: WeightsConfig, two_dof: TwoDofWeights, case: str
                           ) -> WeightSet:
    """The 1-DOF weights of ``case`` with W_s realized at the 2-DOF tone gain
    (``two_dof.tone_gain``: :func:`~hystctl.control.weights.realize` normalizes the
    band-pass peak to it); W_e and W_u of the set are not used by the 2-DOF plant."""
    tone = dataclasses.replace(config.sensor_tone, gain=two_dof.tone_gain)
    return design_weights(dataclasses.replace(config, sensor_tone=tone), case)


def build_two_dof_plant(transducer: TransducerParameters, weights: WeightSet,
                        two_dof: TwoDofWeights) -> GeneralizedPlant:
    """The scaled 2-DOF generalized plant (module docstring); states P, W_r, W_h, W_d,
    W_n, W_s, W_e (and W_ds).  ``weights``: :func:`design_two_dof_weights` (W_r, W_d,
    W_n and W_s are used; W_e and W_u come from ``two_dof``)."""
    P = plant_system(transducer)
    blocks = _blocks(P, weights, two_dof)
    Ws, We, Wh = (dict(blocks)[name] for name in ("W_s", "W_e", "W_h"))
    A = sla.block_diag(*(b.A for _, b in blocks))
    n = A.shape[0]
    off = np.cumsum([0] + [b.nstates for _, b in blocks])
    sl = {name: slice(off[i], off[i + 1]) for i, (name, _) in enumerate(blocks)}
    nw = len(INPUTS)
    B1, B2 = np.zeros((n, nw)), np.zeros((n, 1))
    for col, name in ((0, "W_r"), (1, "W_d"), (2, "W_n"), (3, "W_s"), (5, "W_h"),
                      (6, "W_ds")):
        if name in sl:
            B1[sl[name], col] = dict(blocks)[name].B[:, 0]
    Wd = weights.W_d
    A[sl["P"], sl["W_d"]] = P.B @ Wd.C  # P is driven by u + W_d d (+ W_ds d_s)
    if "W_ds" in sl:
        A[sl["P"], sl["W_ds"]] = P.B @ dict(blocks)["W_ds"].C
    B1[sl["P"], 1] = (P.B @ Wd.D)[:, 0]
    B2[sl["P"], 0] = P.B[:, 0]
    Cr = np.zeros((1, n))
    Cr[:, sl["W_r"]] = weights.W_r.C
    Cr[:, sl["W_h"]] = Wh.C
    Dr = np.zeros((1, nw))
    Dr[0, 0] = weights.W_r.D[0, 0]
    Cy = np.zeros((1, n))
    Cy[:, sl["P"]] = P.C
    A[sl["W_e"], :] += We.B @ (Cr - Cy)  # W_e on W_ref r - y, W_ref = 1
    B1[sl["W_e"], :] += We.B @ Dr
    C1 = np.zeros((2, n))
    C1[0, sl["W_e"]] = We.C[0]
    D12 = np.array([[0.0], [two_dof.control]])
    C2 = np.zeros((2, n))
    C2[0] = Cr[0]
    C2[1] = Cy[0]
    C2[1, sl["W_n"]] = weights.W_n.C[0]
    C2[1, sl["W_s"]] = Ws.C[0]
    D21 = np.zeros((2, nw))
    D21[0] = Dr[0]
    D21[0, 4] = two_dof.reference_noise
    D21[1, 2] = weights.W_n.D[0, 0]
    D21[1, 3] = Ws.D[0, 0]
    rows = np.linalg.norm(D21, axis=1)
    if np.any(rows == 0.0):
        raise SynthesisError("assumption A3 fails for the 2-DOF plant: a measurement has no "
                             "noise feed-through; give two_dof.reference_noise and "
                             "weights.sensor_noise.gain > 0")
    u_scale = 1.0 / float(np.linalg.norm(D12))
    labels = tuple(name for name, b in blocks for _ in range(b.nstates))
    return GeneralizedPlant(
        A=A, B1=B1, B2=B2 * u_scale, C1=C1, C2=C2 / rows[:, None],
        D11=np.zeros((2, nw)), D12=D12 * u_scale, D21=D21 / rows[:, None],
        D22=np.zeros((2, 1)), u_scale=u_scale, e_scale=rows, state_labels=labels,
        filter_states=())


def _blocks(P, weights: WeightSet, two_dof: TwoDofWeights) -> tuple:
    """(name, system) of every block of the 2-DOF plant, in state order."""
    We = ss(np.array([[-two_dof.error_pole]]), np.array([[1.0]]),
            np.array([[two_dof.error_gain]]), np.zeros((1, 1)))
    wh = 2.0 * np.pi * two_dof.hold_cutoff
    Wh = ss(np.array([[-wh]]), np.array([[wh]]), np.array([[two_dof.hold_gain]]),
            np.zeros((1, 1)))
    blocks = (("P", P), ("W_r", weights.W_r), ("W_h", Wh), ("W_d", weights.W_d),
              ("W_n", weights.W_n), ("W_s", weights.W_s), ("W_e", We))
    if two_dof.stroke_disturbance_gain > 0:
        sections = []
        for k in range(1, two_dof.stroke_harmonics + 1):
            w0 = 2.0 * np.pi * two_dof.stroke_frequency * k
            zw = 2.0 * two_dof.stroke_disturbance_damping * w0
            sections.append((np.array([[0.0, 1.0], [-w0 * w0, -zw]]),
                             np.array([[0.0], [1.0]]),
                             np.array([[0.0, two_dof.stroke_disturbance_gain * zw]])))
        blocks += (("W_ds", ss(sla.block_diag(*(a for a, _, _ in sections)),
                               np.vstack([b for _, b, _ in sections]),
                               np.hstack([c for _, _, c in sections]), np.zeros((1, 1)))),)
    return blocks
