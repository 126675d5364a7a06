# hystctl fit, embedded default: synthetic "measured" Terfenol-D data from the
# Section 2.1 parameters (model:), 0.5 % noise, fixed seed; fit the high drive
# (8e4 A/m, near saturation), predict the moderate drive (3e4 A/m).
# Fitted in the observables chi (reversible susceptibility), M_irr (irreversible
# saturation), Hc_bar, b, b_bar, zeta; eta is held at 14 (C, M_R, eta enter only
# through chi and M_irr).  Variable projection: chi, M_irr, zeta are solved exactly
# per density shape and the shape is searched globally.  Hc_bar (weak next to the
# wide density) gets a profile-likelihood interval (7 sweep points + 4 around the
# estimate); a refit at 48x48 quadrature adds the discretization uncertainty.
model:
  coercive_field_mean: 300.0
  remanence: 3.7e4
  reciprocal_slope: 14.0
  coercive_spread: 1.0e8
  interaction_spread: 8.0e8
  density_scale: 2.52e-8
  magnetoelastic_coupling: 4.5e-15
quadrature:
  coercive_points: 64
  interaction_points: 64
  points_per_panel: 8
  truncation: 4.0
synthetic:
  amplitudes: [8.0e4, 3.0e4]
  frequency: 1.0
  samples_per_period: 1200
  periods: 1.25
  noise: 0.005
  seed: 20240
fit:
  use_strain: true
  strain_weight: 1.0
  max_nfev: 200
  profile: [Hc_bar]
  profile_points: 7
  resolution_check: 0.75
  # Final-fit Jacobian directions with relative singular value below this are
  # reported as poorly determined (below 1e-3: not identifiable) in the notes
  # and in weak_directions.
  weak_threshold: 1.0e-2
