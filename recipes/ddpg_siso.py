"""DDPG on the paper machine: `python recipes/ddpg_siso.py [hydra overrides]`.

Reads recipes/config/ddpg_siso.yaml (every hyperparameter is named and explained
there), trains until the solved criterion holds (or the frame budget ends), and
prints where the run directory, summary.json and policy.pt2 / policy.onnx are. Examples:

    python recipes/ddpg_siso.py seed=3
    python recipes/ddpg_siso.py preset=paper
    python recipes/ddpg_siso.py logger.backend=csv agent.action_mode=tanh
    python recipes/ddpg_siso.py plant.tf='{num: [0.1], den: [1, -0.9], dt: 1.0}' \
        plant.u_bounds='[0, 10]' plant.y_bounds='[0, 10]'
    python recipes/ddpg_siso.py resume=outputs/2026-12-13/10-00-00 collector.total_frames=400000
"""

from __future__ import annotations

import hydra
from omegaconf import DictConfig

from torchrl_pc.training.recipe import bad_input_exits, run_recipe


@hydra.main(version_base="1.3", config_path="config", config_name="ddpg_siso")
def main(cfg: DictConfig) -> None:
    with bad_input_exits():  # one line and status 2 for bad input
        run_recipe(cfg)


if __name__ == "__main__":
    main()
