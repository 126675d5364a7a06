# hystctl diagnose / diagnose-synth (make diagnose).  SI units.
diagnose:
  quadrature_points: 64     # 64 x 64 relays: staircase error 0.13 % of range (16 x 16: 1.2 %)
  nominate_z: 3.0           # refit above this; a refitted fingerprint below 4 counts as gone
  holdout_z: 3.0
  min_gain: 0.02            # floor only; holdout_z is the noise-floor test
  bic_margin: 10.0
  fingerprint_fraction: 0.5
synthetic:
  effect: sensor_delay      # the hidden effect of the generated set
  seed: 7
  noise: ar1
  noise_level: 0.003
  ar_coefficient: 0.8
