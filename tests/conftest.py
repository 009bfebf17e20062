import os
from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir

import torchrl_pc.training.config  # noqa: F401  (registers the schema with hydra)

ROOT = Path(__file__).resolve().parents[1]
CONFIG_DIR = ROOT / "recipes" / "config"

os.environ.setdefault("WANDB_MODE", "offline")
os.environ.setdefault("WANDB_SILENT", "true")


@pytest.fixture
def make_cfg():
    """Compose a recipe config with overrides, as `python recipes/<name>.py k=v` would."""

    def _make(*overrides, name="ddpg_siso"):
        with initialize_config_dir(version_base="1.3", config_dir=str(CONFIG_DIR)):
            return compose(config_name=name, overrides=list(overrides))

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
