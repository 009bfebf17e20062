# @package plant
# The paper's high-purity distillation column (eq 7), u in [0, 50], y in [0, 5].
# torchrl_pc.plants.distillation_column
name: distillation_column
kwargs:
  tau: 75.0            # minutes (Skogestad's column; the paper leaves tau open)
  dt: 10.0             # minutes: a 200-step episode spans 2000 min, about 27 tau
