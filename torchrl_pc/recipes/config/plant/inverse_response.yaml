# @package plant
# Inverse response (1 - 5s)/(5s+1)^3, dt 1 min (Astrom & Hagglund 2000's (1-as)/(s+1)^3 at
# a = 1, time x 5); u in [0, 20], y in [0, 10]. torchrl_pc.plants.inverse_response
name: inverse_response
