# hystctl study mismatch at the real task (make milling-50hz): the 50 Hz stroke with the
# feedforward designs of results/feedforward.  SI units.
simulate_config: configs/simulate-50hz.yaml
mismatch:                   # case ii, rod perturbed around the inverse's parameters
  draws: 100
  spread: 0.10              # uniform in [0.9, 1.1] x nominal, each parameter independently
  seed: 20240
  parameters: [coercive_field_mean, remanence, reciprocal_slope, coercive_spread,
               interaction_spread, density_scale]
  end_time: 1.5             # [s] 25 milling periods; metrics after the first
  case: case-ii
