# hystctl study NAME: the studies beyond the paper (make study).  SI units.
simulate_config: configs/simulate.yaml   # every study varies this simulation
speed:                      # milling-50hz: the real 3000 rpm stroke
  stroke_frequency: 50.0    # [Hz]
  milling_start: 1.0        # [s] same rest / ramp / hold as at 1 Hz
  end_time: 1.5             # [s] 25 periods; metrics after the first
  synth_config: configs/synth-50hz.yaml
  reference_center: 50.0    # [Hz] must equal weights.reference.center there
  variants:                 # designs compared (dotted synth keys overriding synth-50hz.yaml)
    recentred: {}           # Section 3.2 literally: only the W_r centre moves to 50 Hz; then
                            # |S(50 Hz)| >= 1/(1 + |W_e P/W_u|^2) = 0.944 (the W_r gain cancels)
    recentred-we-x50:       # plus W_e's gain x50, so |W_e| at 50 Hz equals its 1 Hz value
      weights.error.gain: 9.0e7
  analysis_points: 200      # coarse loop-analysis grid: only the controllers are used
mismatch:                   # case ii, rod perturbed around the inverse's parameters
  draws: 50
  spread: 0.10              # uniform in [0.9, 1.1] x nominal, each parameter independently
  seed: 20240
  parameters: [coercive_field_mean, remanence, reciprocal_slope, coercive_spread,
               interaction_spread, density_scale]
  end_time: 3.0             # [s] cheaper horizon: metrics over the second milling period
  case: case-ii
delta_h:                    # Algorithm 1 step sweep (plus the exact inverse)
  field_steps: [2.0, 10.0, 50.0, 200.0, 1000.0, 5000.0]   # [A/m]
  include_exact: true
bias:                       # bias point H_0 (Section 2.3 leaves it open)
  bias_fields: [-2.0e4, -1.0e4, 0.0, 1.0e4, 2.0e4]       # [A/m]
  cases: [case-ii, case-iii]
  case_iii_design: iii      # case iii with its own design (ii: with the case ii design)
stroke:                     # the reference "magnitude" 1e-4 m, read two ways (Section 4)
  # The paper: "the magnitude of the reference trajectory is 1x10^-4, [so the 5e-6 m tone]
  # represents a 5% noise to data ratio".  The default reading (configs/simulate.yaml) is
  # a 1e-4 m peak-to-peak stroke, r in [0, 1e-4] m: max |r| = 1e-4 m and the tone is 5 % of
  # it, as the paper says.  The reading "amplitude 1e-4 m" taken literally doubles the
  # stroke (r in [0, 2e-4] m, max |r| 2e-4 m, tone 2.5 %) and decides pass / fail: see the
  # study table in the report.
  readings:
    peak-to-peak: {stroke: 1.0e-4, hold_position: 5.0e-5}   # [m] the default
    amplitude: {stroke: 2.0e-4, hold_position: 1.0e-4}      # [m] the literal reading
scale_factor:               # case iii kappa about its chord slope, H_0 fixed (the bias study
  factors: [0.8, 0.9, 1.0, 1.1, 1.2]   # moves H_0 and kappa together)  [1]
  case: case-iii
discrepancy:                # hystctl study discrepancy DIAGNOSE_RESULT: the closed-loop cost of a
  cases: [case-i, case-ii, case-iii]   # diagnosed extension, three ways (rod / inverse model)
  variant: recentred-we-x50 # the speed.variants design run at 50 Hz (the 1 Hz runs: hystctl synth's)
  high_frequency: auto      # 50 Hz stroke too when the extension is rate dependent
  min_difference: 1.0e-8    # [m] smallest extra peak error counted (0.5 % of the tolerance)
  probes: 3                 # round-off probes per run; an extra error must exceed 2x their spread
round_trip:                 # hystctl study round-trip FIT_RESULT: fitted model vs the generating set
  cases: [case-ii, case-iii]
  quantities: [chi, M_irr, Hc_bar, b, b_bar]   # 95 % intervals propagated, one at a time

robust:                     # hystctl study robust: the mismatch-robust weight search (make robust)
  synth_config: configs/synth.yaml
  structure: feedforward    # the feedback corrects only the remainder; 1dof: 2 % of draws meet 2 um
  candidates: 100           # candidate 0: synth.yaml as it is; then seeded log-uniform draws of
  draws: 200                # the ranges below; each judged over 200 case ii mismatch draws
  seed: 31
  ranges:                   # the weights the paper leaves open (docs/weights.md)
    weights.sensor_tone.gain: [5.0e-7, 5.0e-5]      # [m] W_s: the 60 Hz tone kept out of y
    weights.error.gain: [5.0e5, 5.0e6]              # [1/(m s)] W_e: low-frequency rejection
    weights.sensor_noise.gain: [1.0e-7, 1.0e-6]     # [m] W_n (A3's D21)
    weights.disturbance_ii.gain: [1.0e2, 1.0e4]     # [A/m] W_d ii: the inversion error
