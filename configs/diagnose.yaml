# hystctl diagnose / diagnose-synth (make diagnose).  SI units.
diagnose:
  quadrature_points: 64     # 64 x 64 relays: staircase error 0.13 % of range (16 x 16: 1.2 %)
  nominate_z: 2.0           # refit above this (AR(1) fingerprints are small); below 4 after the refit counts as gone
  nominate_z_generic: 3.0   # the same for the lognormal and offset fingerprints (any base misfit shows there)
  holdout_z: 3.0
  min_gain: 0.02            # floor only; holdout_z is the noise-floor test
  bic_margin: 10.0
  fingerprint_fraction: 0.5
  # misfit-dominated regime (no measurable noise floor: the residual's differences have
  # lag-1 >= misfit_rho, the clip, and the base held-out residual >= misfit_ratio x that
  # upper-bound noise): refit every testable cause, accept on a held-out gain >= misfit_gain
  # on every held-out file (5x the largest null-set gain, 5.3 % over 60 seeds)
  misfit_rho: 0.95
  misfit_ratio: 1.5
  misfit_gain: 0.25
  symmetric_density: true  # tie the general density's (H_c, H_e) and (H_c, -H_e) weights (docs/diagnosis.md)
synthetic:
  effect: sensor_delay      # the hidden effect of the generated set
  seed: 7
  noise: ar1
  noise_level: 0.003
  ar_coefficient: 0.8
