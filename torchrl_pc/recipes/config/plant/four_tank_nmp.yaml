# @package plant
# Johansson (2000) quadruple tank, nonlinear, at the non-minimum-phase point P+, 2x2,
# dt 10 s; pump voltages u in [1, 5] V, level sensors y in [2, 10] V.
# torchrl_pc.plants.four_tank_nmp
name: four_tank_nmp
