# @package plant
# Delay-dominant e^(-8s)/(2s+1), dt 1 min (Astrom & Hagglund 2000's batch at T = 0.25, time
# x 8); u in [0, 20], y in [0, 10]. torchrl_pc.plants.delay_dominant
name: delay_dominant
