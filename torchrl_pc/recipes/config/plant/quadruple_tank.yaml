# @package plant
# Johansson (2000) quadruple tank, minimum-phase operating point P-, 2x2, dt 10 s; deviation
# variables, pump voltages u in [-3, 3] V, level sensors y in [-2, 2] V.
# torchrl_pc.plants.quadruple_tank
name: quadruple_tank
