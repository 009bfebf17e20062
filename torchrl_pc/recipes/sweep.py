"""A sweep on Ray Tune: `torchrl-pc sweep [hydra overrides of the sweep section]` (in a
checkout also `python recipes/sweep.py [overrides]`; needs the `ray` extra).

Reads config/sweep.yaml beside this module (the keys are SweepConfig's,
torchrl_pc/training/sweep.py; `torchrl-pc keys sweep`), composes and validates every
trial's recipe config (config/ddpg_siso.yaml or ddpg_mimo.yaml with the sweep's
overrides), runs the trials on Ray (here: one trial per core; `sweep.address=...`: an
existing cluster), and writes results.csv, curves.csv and best_config.yaml into the
sweep's directory. Examples:

    torchrl-pc sweep 'sweep.params={agent.exploration: [ou, gaussian]}' sweep.seeds='[0,1,2]'
    torchrl-pc sweep sweep.scheduler=asha sweep.search=random sweep.num_samples=16 \
        'sweep.params={loss.tau: {low: 0.0005, high: 0.01, log: true}}'
"""

from __future__ import annotations

from pathlib import Path

import hydra
from omegaconf import DictConfig

import torchrl_pc.training.sweep as sweep  # registers the sweep schema with hydra
from torchrl_pc.validation import bad_input_exits


@hydra.main(version_base="1.3", config_path="config", config_name="sweep")
def main(cfg: DictConfig) -> None:
    from hydra.core.hydra_config import HydraConfig

    with bad_input_exits():  # one line and status 2 for bad input
        s = sweep.make_sweep_config(cfg)
        out = s.out_dir or HydraConfig.get().runtime.output_dir
        if s.name is None:
            s.name = Path(out).parent.name + "-" + Path(out).name
        sweep.run_sweep(s, out_dir=out)


if __name__ == "__main__":
    main()
