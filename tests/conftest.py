import os
from pathlib import Path

import pytest
from torchrl_pc.training import compose_recipe

ROOT = Path(__file__).resolve().parents[1]
CONFIG_DIR = ROOT / "recipes" / "config"

os.environ.setdefault("WANDB_MODE", "offline")
os.environ.setdefault("WANDB_SILENT", "true")


@pytest.fixture
def make_cfg():
    """Compose a recipe config with overrides, as `python recipes/<name>.py k=v` would."""

    def _make(*overrides, name="ddpg_siso"):
        return compose_recipe(name, overrides, config_dir=CONFIG_DIR)

    return _make


def exploration_samples(agent, td, mean, steps):
    """``steps`` exploratory actions of ``agent.policy`` from ``td``, minus ``mean``, the OU
    state carried from one step to the next as a collector carries it: ``[steps, N, n_u]``."""
    import torch
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    samples = []
    with torch.no_grad(), set_exploration_type(ExplorationType.RANDOM):
        for _ in range(steps):
            out = agent.policy(td.clone())
            samples.append(out["action"] - mean)
            td["is_init"] = torch.zeros_like(td["is_init"])
            for k in ("_ou_prev_noise", "_ou_steps"):
                if k in out.keys():
                    td[k] = out[k]
    return torch.stack(samples)
