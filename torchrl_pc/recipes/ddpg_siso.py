"""DDPG on a SISO plant, the paper machine by default: `torchrl-pc train [hydra overrides]`
(in a checkout also `python recipes/ddpg_siso.py [overrides]`).

Reads config/ddpg_siso.yaml beside this module (every key, its default and meaning:
`torchrl-pc keys`), trains until the solved criterion holds (or the frame budget ends),
and prints where the run directory, summary.json and policy.pt2 / policy.onnx are.
Examples:

    torchrl-pc train seed=3
    torchrl-pc train plant=fopdt
    torchrl-pc train preset=paper
    torchrl-pc train logger.backend=csv agent.action_mode=tanh
    torchrl-pc train plant.tf='{num: [0.1], den: [1, -0.9], dt: 1.0}' \
        plant.u_bounds='[0, 10]' plant.y_bounds='[0, 10]'
    torchrl-pc train resume=outputs/2026-12-13/10-00-00 collector.total_frames=400000
"""

from __future__ import annotations

import hydra
from omegaconf import DictConfig

from torchrl_pc.training.recipe import run_recipe
from torchrl_pc.validation import bad_input_exits


@hydra.main(version_base="1.3", config_path="config", config_name="ddpg_siso")
def main(cfg: DictConfig) -> None:
    with bad_input_exits():  # one line and status 2 for bad input
        run_recipe(cfg)


if __name__ == "__main__":
    main()
