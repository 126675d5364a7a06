# make e2e: the README's whole path on one generated rod with a known effect.  SI units.
# hystctl diagnose-synth writes the rod's loops in the measured-data format
# (../shared/docs/data-format.md) from a Terfenol-D-like set with the hidden effect below;
# hystctl fit fits its slow major loop, hystctl diagnose all files, and the fitted and
# diagnosed models then drive simulate and study discrepancy.
diagnose:
  quadrature_points: 64     # as configs/diagnose.yaml (make diagnose): the same settings
  nominate_z: 2.0
  nominate_z_generic: 3.0
  holdout_z: 3.0
  min_gain: 0.02
  bic_margin: 10.0
  fingerprint_fraction: 0.5
  misfit_rho: 0.95
  misfit_ratio: 1.5
  misfit_gain: 0.25
  symmetric_density: true
synthetic:
  effect: rate_dependence   # eddy-current field tau dM/dt: the effect whose cost scales with the stroke rate
  seed: 7
  noise: ar1
  noise_level: 0.003
  ar_coefficient: 0.8
