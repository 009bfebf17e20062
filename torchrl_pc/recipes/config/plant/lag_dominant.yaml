# @package plant
# Lag-dominant e^(-s)/(50s+1), dt 1 min (Astrom & Hagglund 2000, e^(-s)/(1+sT), T = 50);
# u in [0, 20], y in [0, 10]. torchrl_pc.plants.lag_dominant
name: lag_dominant
