# @package plant
# Wood & Berry (1973) binary distillation column, 2x2, dead times 1-7 min, dt 1 min;
# deviation variables, u in [-0.5, 0.5] lb/min, y in [-2, 2] mol %. torchrl_pc.plants.wood_berry
name: wood_berry
