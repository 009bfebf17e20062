# @package plant
# pc-gym's exothermic CSTR, nonlinear: states [Ca, T], coolant temperature Tc in
# [295, 302] K, output Ca in [0.7, 1.0] mol/L, dt 26/60 min; operating point Tc 298.5 K.
# torchrl_pc.plants.cstr
name: cstr
