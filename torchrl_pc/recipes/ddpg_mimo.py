"""DDPG on the distillation column (MIMO): `torchrl-pc train-mimo [hydra overrides]` (in a
checkout also `python recipes/ddpg_mimo.py [overrides]`).

Reads config/ddpg_mimo.yaml beside this module: the column of eq (7) with tau = 75 min,
sampled every 10 min (a 200-step episode spans 2000 min, about 27 tau), inputs
in [0, 50], outputs in [0, 5], reachable setpoint pairs with |y1 - y2| <= 0.5.
Trains until the MIMO solved criterion holds and prints where the run is.
"""

from __future__ import annotations

import hydra
from omegaconf import DictConfig

from torchrl_pc.training.recipe import run_recipe
from torchrl_pc.validation import bad_input_exits


@hydra.main(version_base="1.3", config_path="config", config_name="ddpg_mimo")
def main(cfg: DictConfig) -> None:
    with bad_input_exits():  # one line and status 2 for bad input
        run_recipe(cfg)


if __name__ == "__main__":
    main()
