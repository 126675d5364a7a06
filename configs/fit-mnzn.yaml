# hystctl fit on measured MnZn ferrite B-H loops (../shared/data/measured, no
# strain, no time): fit the largest loop, predict the three smaller ones.
# Starting values come from the data (hem_initial_guess); eta = 14 is only the
# reference that splits C/eta and C*M_R into C and M_R.  Without strain data
# zeta is not fitted.
model:
  coercive_field_mean: 10.0
  reciprocal_slope: 14.0
quadrature:
  coercive_points: 64
  interaction_points: 64
data: [../shared/data/measured/mnzn-ferrite/loop_4_Hmax_80.csv]
validate:
  - ../shared/data/measured/mnzn-ferrite/loop_1_Hmax_8.csv
  - ../shared/data/measured/mnzn-ferrite/loop_2_Hmax_16.csv
  - ../shared/data/measured/mnzn-ferrite/loop_3_Hmax_40.csv
fit:
  use_strain: false
  profile: [Hc_bar]
