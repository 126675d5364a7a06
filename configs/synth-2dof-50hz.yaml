# hystctl synth --structure 2dof at the real milling speed (3000 rpm = 50 Hz stroke):
# configs/synth-50hz.yaml (its transducer, W_r re-centred at 50 Hz, W_d, W_n and the shape
# of W_s) plus the two_dof section: the weights of the two-input design that differ from
# the 1-DOF ones (hystctl.control.twodof).  Every two_dof value is our choice.
transducer:               # (21), paper Section 2.3
  damping: 7.8899e3       # c [1/s] (paper)
  stiffness: 6.4251e7     # k [1/s^2] (paper)
  gain: 1.3724e-2         # varsigma [m s^-2 per A/m] (paper)
weights:
  sensor_tone:            # W_s: Chebyshev I band-pass on the 60 Hz sensor noise s
    center: 60.0          # [Hz] (paper)
    bandwidth: 10.0       # [Hz] (paper)
    order: 6              # cheby1 N (paper: "sixth-order"); a band-pass has 2N = 12 states
    ripple: 0.5           # [dB] choice: common Chebyshev default; 0.1-1 dB barely moves |S|
    gain: 5.0e-7          # [m] choice: 5 % noise-to-data (Section 4) of a 10 um reference
  sensor_noise:           # W_n: Butterworth high-pass on the broadband sensor noise n
    cutoff: 20.0          # [Hz] as configs/synth.yaml (engineer C2: was 2 kHz; see docs/weights.md)
    order: 4              # (paper: fourth-order)
    gain: 3.0e-7          # [m] as configs/synth.yaml (C2: was 1e-7); it is D21 (A3), so nonzero
    btype: highpass
  reference:              # W_r: Chebyshev I band-pass on the reference r
    center: 50.0          # [Hz] 3000 rpm; the only change from configs/synth.yaml
    bandwidth: 1.0        # [Hz] (paper)
    order: 6              # cheby1 N (paper: "sixth-order")
    ripple: 0.5           # [dB] choice, as W_s
    gain: 1.0e-5          # [m] choice: a 10 um reference amplitude
  disturbance_ii:         # W_d case ii (inversion error, Figure 13b): Butterworth low-pass
    cutoff: 400.0         # [Hz] (paper)
    order: 1              # choice: the paper warns higher orders add states; 1 keeps 32 states
    gain: 1.0e3           # [A/m] choice: inversion error ~ 1e3 A/m
    btype: lowpass
  disturbance_iii:        # W_d case iii (uncompensated hysteresis, Figure 14b)
    cutoff: 10.0          # [Hz] (paper)
    order: 4              # (paper: fourth-order)
    gain: 1.0e4           # [A/m] choice: hysteresis ~ 10x the inversion error (Section 3.2)
    btype: lowpass
  error:                  # W_e = gain / (s + pole)
    gain: 1.8e6           # gamma_e (paper)
    pole: 1.0e-8          # eps_e [1/s] (paper; used as published, structural treatment)
  control: 5.0e-6         # W_u [1 per A/m] (paper)
synthesis:
  gamma_min: null         # null: gamma_max * 1e-4
  gamma_max: null         # null: 1.01 x the H2 design's closed-loop H-infinity norm
  rel_tol: 1.0e-3         # bisection stops at gamma_hi / gamma_lo - 1 < rel_tol
  backoff: 0.01           # controller built at (1 + backoff) * gamma_hi
  max_iter: 60            # hard bound on bisection steps
  filter_treatment: structural   # W_e state: Y = blkdiag(Y11, 0) (see control/synthesis.py)
analysis:
  f_min: 0.01             # [Hz]
  f_max: 10000.0          # [Hz]
  points: 2000
two_dof:                  # the 2-DOF generalized plant (docs/simulation.md, 2-DOF)
  error_gain: 6.0e7       # W_e = gain / (s + pole) on r - y (the true y, not y_measured) [1/(m s)]
  error_pole: 1.0         # [1/s] W_e is driven by the plant here, so not the 1e-8 of (22): A5
  tone_gain: 5.0e-6       # [m] W_s scaled to the tone the loop must reject (Section 4: 5 um)
  reference_noise: 1.0e-8 # [m] epsilon_r on the measured r: D21 full row rank (A3)
  control: 5.0e-6         # W_u [1 per A/m] (the paper's)
  hold_gain: 5.0e-5       # [m] W_h, the ramp and hold the stroke is centred on (50 um)
  hold_cutoff: 1.0        # [Hz] W_h corner
