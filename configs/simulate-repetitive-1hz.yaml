# hystctl simulate at the paper's 1 Hz stroke with a repetitive controller
# (configs/synth-repetitive-1hz.yaml; make repetitive-1hz): configs/simulate.yaml with a
# 13 s horizon: 8 learning periods, then 4 judged ones.
# SI units throughout; every key is documented in the dataclass it maps to.
reference:            # Figure 1b (hystctl.simulation.reference.ReferenceTrajectory)
  ramp_start: 0.1     # [s] end of the rest
  ramp_end: 0.5       # [s] head adjacent to the part
  milling_start: 1.0  # [s] end of the hold
  end_time: 13.0      # [s] metrics: after the 8 learning periods, 9-13 s
  hold_position: 5.0e-5   # [m] centre of the stroke
  stroke: 1.0e-4          # [m] peak-to-peak; the paper's reference magnitude.  CHOICE THAT
                          # DECIDES PASS/FAIL: the paper's "magnitude 1e-4" with the 5e-6 m
                          # tone as "5% noise to data" means max |r| = 1e-4 m, i.e. this
                          # peak-to-peak reading.  Read as an amplitude (another reading:
                          # stroke 2e-4, hold 1e-4) cases i/ii fail 2 um (2.7-2.9 um) and
                          # case iii reaches 6.5/7.8 um: `hystctl study stroke` runs both.
  stroke_frequency: 1.0   # [Hz] normalized milling frequency (Section 4)
noise:                # sensor noise s of Section 4 (SensorNoise)
  amplitude: 5.0e-6   # [m] 5 % of the reference
  frequency: 60.0     # [Hz]
  phase: 0.0          # [rad]
  broadband_rms: 0.0  # [m] n is omitted, as in the paper's examples
  seed: 0
loop:                 # LoopSettings
  control_rate: 20000.0     # [Hz] controller, inverse and forward model rate
  bias_field: 0.0           # [A/m] H_0; M_0 on the initial curve (see README)
  inverse: algorithm1       # case ii: Algorithm 1 (or exact)
  inverse_field_step: 50.0  # [A/m] Delta-H, "large" for real time
  scale_factor: null        # case iii kappa; null = chord slope of the biased loop
  tolerance: 2.0e-6         # [m]
  divergence_limit: 1.0e-3  # [m] |r - y| beyond this: unstable, stop
quadrature:           # of (14): 256 x 256 relays, as configs/simulate-repetitive-50hz.yaml.  At
  coercive_points: 256     # 64 x 64 one relay jump is ~1 % of the stroke in M (~1 um of y): a
  interaction_points: 256  # mismatched rod's relays switch where the nominal inverse's do not,
                           # a staircase no loop can follow, and it decides the 1 Hz mismatch
                           # peak.  Draw 137 of seed 20240 (H2, judged peak) at 64 / 128 / 192 /
                           # 256 / 384 / 512 points: 2.18 / 0.67 / 0.48 / 0.35 / 0.28 / 0.25 um
                           # (without the repetitive part 2.15 um at 64, 0.54 um at 256)
  points_per_panel: 8
  truncation: 4.0
controllers:
  results_dir: results/repetitive-1hz   # synth-<kind>-<design>.h5 of make repetitive-1hz
  synth_config: configs/synth-repetitive-1hz.yaml
checks:               # RunChecks: stored with every result and shown in the report
  halved_step: true           # re-run at 2 x control_rate; store the change of the peak
  convergence_threshold: 0.05 # 5 % (a choice): above it the run is marked NOT converged
  convergence_probes: 3       # and 3 round-off probes per rate must agree within it too
  no_tone: true               # re-run with noise.amplitude 0; store its peak (diagnostics)
  settled: true               # also run to the periodic steady state: settled peak / RMS
  settle_tolerance: 0.03      # settled: per-period peaks agree within 3 % to the cap
  settle_window: 10           #   over at least 10 periods (relay jitter ~1-2 %)
  settle_max_periods: 40      #   cap on the milling periods of the long run
  ensemble: auto              # auto: ensemble when not converged; always; never
  ensemble_members: 16        # per rate, at control_rate and 2 x control_rate (32 runs)
  ensemble_perturbation: 1.0e-12  # relative initial-state round-off of the members
