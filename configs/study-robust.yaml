# hystctl study mismatch of the tuned design (make robust): configs/synth-robust.yaml
# synthesized with --structure feedforward, judged over 200 +-10 % mismatch draws in
# case ii, as each candidate of `hystctl study robust` was.  SI units.
simulate_config: configs/simulate.yaml
mismatch:                   # case ii, rod perturbed around the inverse's parameters
  draws: 200
  spread: 0.10              # uniform in [0.9, 1.1] x nominal, each parameter independently
  seed: 20240
  parameters: [coercive_field_mean, remanence, reciprocal_slope, coercive_spread,
               interaction_spread, density_scale]
  end_time: 3.0             # [s] metrics over the second milling period
  case: case-ii
