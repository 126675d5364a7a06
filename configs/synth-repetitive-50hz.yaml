# hystctl synth at the real task, 3000 rpm (a 50 Hz stroke), with the whole controller in
# the config: the synthesized 2-DOF feedback of configs/synth-2dof-50hz.yaml (its weights,
# unchanged, below) plus a plug-in repetitive part (hystctl.control.repetitive) whose
# internal model repeats the 20 ms stroke.  `hystctl synth --h2|--hinf THIS --case case-ii|case-iii`
# writes both; the stability check |Q (1 - L T)| < 1 runs at synth time and refuses a
# design that violates it.  --structure only overrides controller.structure.
controller:
  structure: 2dof         # the 2-DOF loop follows the stroke's harmonics (|T_r| 0.5-1.5
                          # at 50-700 Hz) and notches the 60 Hz tone; the 1-DOF loops of
                          # configs/synth.yaml have |T| 0.1-0.2 at 50 Hz (W_r at 1 Hz)
repetitive:               # RepetitiveSettings; choices: docs/simulation.md, repetitive
  enabled: true
  stroke_frequency: 50.0  # [Hz] N = 20000 / 50 = 400 samples per period
  control_rate: 20000.0   # [Hz] = loop.control_rate of configs/simulate-repetitive-50hz.yaml
  q_cutoff: 500.0         # [Hz] learn the first 10 harmonics; the loop is least known above
                          # (1000 Hz: case ii as well, but case iii H2 diverges slowly)
  q_gain: 0.99            # Q's DC gain: the margin where L T ~ 0 (the tone's notch)
  learning_gain: 0.4      # g: each period keeps about 1 - g |T_r| of what repeats.  0.5 with
                          # 150 taps failed the exact check next to the notch (1.004 /
                          # 1.013 at 59.5 Hz, H2 / H-inf; the old 2.5 Hz grid stepped over it)
  learning_filter: phase  # L = g e^(-j arg T_r) (FIR fit): L T = g |T_r| >= 0, each period
                          # keeps 0.64-0.82 of what repeats at 50-150 Hz (adjoint: 0.85-0.9)
  learning_taps: 199      # [samples] half-width of that FIR, the longest under half a period:
                          # it follows T_r's phase next to the notch best (checked 0.995 / 0.997)
  notch_frequency: 60.0   # [Hz] the sensor tone is not periodic in 20 ms: not learned
  notch_width: 5.0        # [Hz]
  inject: auto            # 2dof: the correction goes to K's reference input
  margin: 0.002           # max |Q (1 - L T)| <= 0.998 over every checked loop
  plant_spread: 0.1       # checked loops: k, c, varsigma at 0.9 / 1.1 (all 8 corners)
  actuator_gain_range: [0.8, 1.2]  # M per command: the +-10 % rod draws move it ~ +-10 %
  judge_after_periods: 20 # pass / fail on the milling phase after 20 periods (0.4 s)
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
