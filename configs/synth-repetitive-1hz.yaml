# hystctl synth at the paper's 1 Hz stroke with a repetitive controller: the
# mismatch-robust weights of configs/synth-robust.yaml (feedforward structure, unchanged
# below) plus a plug-in repetitive part (hystctl.control.repetitive) whose internal model
# repeats the 1 s stroke.  The whole controller is in this file.
controller:
  structure: feedforward  # the robust design's structure (synth-robust.yaml)
repetitive:
  enabled: true
  stroke_frequency: 1.0   # [Hz] N = 20000 samples per period
  control_rate: 20000.0   # [Hz] = loop.control_rate of configs/simulate-repetitive-1hz.yaml
  q_cutoff: 30.0          # [Hz] the first 30 harmonics (at 100 Hz the check fails: 1.05
                          # at 50 Hz, where this 1-DOF loop's phase turns)
  q_gain: 0.99
  learning_gain: 0.8      # each period keeps 0.3-0.5 of what repeats at 1-10 Hz (0.5: 0.6-0.74;
                          # after 5 periods the 95th percentile of 200 draws was 1.86 um at
                          # 64 x 64 relays; the 256 x 256 loop: CHANGELOG.md, 2026-12-24)
  learning_filter: phase  # L = g e^(-j arg T): L T = g |T| >= 0
  learning_taps: 150
  notch_frequency: 60.0   # [Hz] the sensor tone is not learned
  notch_width: 5.0
  inject: auto            # feedforward: into the error the feedback reads
  margin: 0.002
  plant_spread: 0.1
  actuator_gain_range: [0.8, 1.2]
  judge_after_periods: 8  # judged on the milling periods after 8 s of learning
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
    gain: 3.110155730236345e-05   # [m] tuned (study robust); synth.yaml 5.0e-7
  sensor_noise:           # W_n: Butterworth high-pass on the broadband sensor noise n
    cutoff: 20.0          # [Hz] choice (was 2 kHz): n weighted from an octave above the 10 Hz W_d iii
                          # band up, so a weight bounds the loop between the W_d band and the
                          # resonance.  With 2 kHz none did: case iii ended at PM 0.07 deg, max|S|
                          # +58 dB, unstable sampled at 20 kHz.  5 Hz costs case ii (2.05 um
                          # simulated), 30 Hz case iii (PM 25 deg); see docs/weights.md
    order: 4              # (paper: fourth-order)
    gain: 4.319233330348996e-07   # [m] tuned (study robust); synth.yaml 3.0e-7; D21 (A3), so nonzero;
                          # 1e-7 leaves case iii at PM 38 deg / max|S| +6.3 dB (its simulation
                          # diverges), 1e-6 costs case ii PM (49 deg) and error (2.1 um)
    btype: highpass
  reference:              # W_r: Chebyshev I band-pass on the reference r
    center: 1.0           # [Hz] (paper); set 50.0 for 3000 rpm (Section 3.2)
    bandwidth: 1.0        # [Hz] (paper)
    order: 6              # cheby1 N (paper: "sixth-order")
    ripple: 0.5           # [dB] choice, as W_s
    gain: 1.0e-5          # [m] choice: a 10 um reference amplitude
  disturbance_ii:         # W_d case ii (inversion error, Figure 13b): Butterworth low-pass
    cutoff: 400.0         # [Hz] (paper)
    order: 1              # choice: the paper warns higher orders add states; 1 keeps 32 states
    gain: 1551.1275125522332      # [A/m] tuned (study robust); synth.yaml 1.0e3
    btype: lowpass
  disturbance_iii:        # W_d case iii (uncompensated hysteresis, Figure 14b)
    cutoff: 10.0          # [Hz] (paper)
    order: 4              # (paper: fourth-order)
    gain: 1.0e4           # [A/m] choice: hysteresis ~ 10x the inversion error (Section 3.2)
    btype: lowpass
  error:                  # W_e = gain / (s + pole)
    gain: 1646538.6973252695      # tuned (study robust); the paper's gamma_e is 1.8e6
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
