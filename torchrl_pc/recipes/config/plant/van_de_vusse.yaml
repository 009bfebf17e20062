# @package plant
# The isothermal van de Vusse reactor, nonlinear: states [Ca, Cb], dilution rate F/V in
# [0.1, 1.0] 1/min, output Cb in [0.3, 1.3] mol/L, dt 0.1 min; operating point F/V 4/7.
# torchrl_pc.plants.van_de_vusse
name: van_de_vusse
