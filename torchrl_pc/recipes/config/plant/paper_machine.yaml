# @package plant
# The paper machine of eq (6), corrected (FACTS.md): y[t+1] = 0.6 y[t] + 0.05 u[t], dt 1 s,
# u in [0, 100], y in [0, 10]. torchrl_pc.plants.paper_machine
name: paper_machine
