import os
from pathlib import Path

if os.environ.get("PYTEST_XDIST_WORKER"):  # `make test`: the workers share the cores, so
    for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS"):  # one thread each (and for the
        os.environ.setdefault(var, "1")  # recipes they start), set before torch loads

import pytest
import torch
from torchrl_pc.recipes import CONFIG_DIR  # the recipes' configs (tests import it from here)
from torchrl_pc.training import compose_recipe

if os.environ.get("PYTEST_XDIST_WORKER"):
    torch.set_num_threads(int(os.environ["OMP_NUM_THREADS"]))

ROOT = Path(__file__).resolve().parents[1]

os.environ.setdefault("WANDB_MODE", "offline")
os.environ.setdefault("WANDB_SILENT", "true")


def pytest_collection_modifyitems(config, items):
    """The slow tests first (in their order), so that across workers the long ones
    overlap instead of one finishing alone at the end."""
    items.sort(key=lambda item: item.get_closest_marker("slow") is None)


@pytest.fixture
def make_cfg():
    """Compose a recipe config with overrides, as `torchrl-pc train k=v` (name ddpg_siso) would,
    without the ONNX files (``export.onnx=false``: about 2 s a run) unless a test's
    overrides ask for them (``export.onnx=true``: the last value of a key wins)."""

    def _make(*overrides, name="ddpg_siso"):
        return compose_recipe(name, ["export.onnx=false", *overrides], config_dir=CONFIG_DIR)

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
