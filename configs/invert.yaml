# hystctl invert: Figure 7 of Smith & Nealis (Section 2.2, "Example - Inverse Compensation").
# A 1 Hz sine of magnitude 4e5 A/m is the TARGET magnetization; it goes through
# the inverse, the returned field through the forward model (14); d = M - target.
material: terfenol-d          # Section 2.1 parameters (Hc_bar 300 A/m, M_R 3.7e4 A/m, ...)
# 64 x 64 (not the 32 x 32 default): at 32 x 32 the largest single relay jump is
# 1.27e4 A/m = 3.2 % of 4e5 A/m, a floor no inverse of the discretized model can beat
# where a target falls inside a jump; at 64 x 64 it is 0.99 %, so the paper's "under
# 1 %" is reachable.  Rerun with 32 here to see the 32 x 32 numbers in the README.
quadrature:
  coercive_points: 64         # N_i [-]
  interaction_points: 64      # N_j [-]
  points_per_panel: 8         # Gauss-Legendre order per panel [-]
  truncation: 4.0             # half-width of each truncated domain [standard deviations]
signal:
  amplitude: 4.0e5            # [A/m], the paper's magnitude
  frequency: 1.0              # [Hz], the paper's 1 Hz
  # [Hz]: 1 kHz, a real-time controller rate for a 1 Hz milling signal; 1000
  # samples per period keep the target step per sample below 0.63 % of the
  # amplitude (2 pi / 1000), well inside the 1 % the paper reports.
  sample_rate: 1000.0
  duration: 2.0               # [s]: the initial curve from the demagnetized state, then a full major loop
inverse:
  field_step: 2.0             # Delta-H of Algorithm 1 [A/m], as in Figure 7
  nearest_side: true          # exact inverse: nearer side of a relay jump
  initial_field: 0.0          # [A/m]
