# @package plant
# Integrating level loop 0.2 e^(-2s)/s, min, dt 1 min: a tank with pumped outflow (area
# 5 m^2) fed through a 2 min pipe; u = inflow - outflow in [-1, 1] m^3/min, y = level in
# [0, 10] m. torchrl_pc.plants.integrating
name: integrating
