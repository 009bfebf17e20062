# @package plant
# Second order plus dead time e^(-2s)/((10s+1)(4s+1)), dt 1 min (Skogestad 2003's half-rule
# family); u in [0, 20], y in [0, 10]. torchrl_pc.plants.sopdt
name: sopdt
