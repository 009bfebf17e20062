# @package plant
# First order plus dead time 2 e^(-3s)/(10s+1), min, dt 1 min (SIMC's textbook loop,
# Skogestad 2003); u in [0, 10], y in [0, 10]. torchrl_pc.plants.fopdt
name: fopdt
