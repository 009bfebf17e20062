# @package plant
# Johansson (2000) quadruple tank, non-minimum-phase operating point P+ (a right-half-plane
# transmission zero), 2x2, dt 10 s; u in [-3, 3] V, y in [-2, 2] V.
# torchrl_pc.plants.quadruple_tank_nmp
name: quadruple_tank_nmp
