import os
from pathlib import Path

if os.environ.get("PYTEST_XDIST_WORKER"):  # `make test`: the workers share the cores, so
    for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS"):  # one thread each (and for the
        os.environ.setdefault(var, "1")  # recipes they start), set before torch loads

import pytest
from torchrl_pc.recipes import CONFIG_DIR  # the recipes' configs (tests import it from here)

if os.environ.get("PYTEST_XDIST_WORKER"):  # (torch is imported here and by the tests, not
    import torch  # by xdist's controller process, which runs no test)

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

    from torchrl_pc.training import compose_recipe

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


def closed_loop(step, scenario, plant, env_kwargs, *, start=None):
    """Close ``step(y_measured, y_set) -> u`` (tensors ``[B, n]``) around the plant on
    ``scenario``'s env, step by step as a plant PC would: the per-episode IAE (the project's
    ``tracking_error``, as the env evaluation sums it) and the inputs ``[B, T, n_u]``.
    ``start(td)``, if given, sees the reset tensordict first (to start a controller's state
    at the plant's rest)."""
    import torch
    from torchrl_pc.evaluation.metrics import tracking_error

    env = scenario.make_env(plant, scenario.noise_seeds[0], **env_kwargs)
    td = env.reset_to(scenario.y0, scenario.y_set)
    if start is not None:
        start(td)
    ys, sps, inputs = [td["y"]], [td["y_set"]], []
    with torch.no_grad():
        for _ in range(scenario.steps):
            u = step(td["y_measured"], td["y_set"])
            inputs.append(u)
            td = env.step(td.empty().set("action", u))["next"]
            ys.append(td["y"]), sps.append(td["y_set"])
    e = tracking_error(torch.stack(ys, 1), torch.stack(sps, 1)).abs()
    return e[:, 1:].sum((1, 2)), torch.stack(inputs, 1)
