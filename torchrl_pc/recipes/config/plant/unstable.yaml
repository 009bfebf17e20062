# @package plant
# Open-loop unstable reactor temperature 1.09 e^(-0.05s)/(0.353s - 1), min, dt 0.05 min:
# the first-order unstable reduction of an exothermic CSTR at its middle steady state
# (Seborg, Edgar & Mellichamp; pc-gym's cstr parameters); u = coolant - 300 K in
# [-10, 10], y = reactor temperature - 350 K in [-5, 5]. torchrl_pc.plants.unstable
name: unstable
