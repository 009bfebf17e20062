import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import torchrl_pc  # registers the ids
from torchrl_pc.envs import GYM_IDS, ProcessControlGymEnv
from torchrl_pc.plants import LTIPlant


@pytest.mark.parametrize("env_id", sorted(GYM_IDS))
def test_registered_and_passes_check_env(env_id):
    env = gym.make(env_id)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # advice on unbounded observation / unnormalised actions
        check_env(env.unwrapped, skip_render_check=True)


def test_reset_honours_seed():
    env = gym.make("torchrl_pc/PaperMachine-v0", output_noise_var=0.1)
    a, _ = env.reset(seed=123)
    seq_a = [env.step(np.array([30.0], dtype=np.float32))[0] for _ in range(5)]
    b, _ = env.reset(seed=123)
    seq_b = [env.step(np.array([30.0], dtype=np.float32))[0] for _ in range(5)]
    c, _ = env.reset(seed=124)
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(np.stack(seq_a), np.stack(seq_b))
    assert not np.array_equal(a, c)


def test_truncated_at_max_steps():
    env = gym.make("torchrl_pc/PaperMachine-v0", max_steps=12, settle_steps=0)
    env.reset(seed=0)
    flags = [env.step(env.action_space.sample())[3] for _ in range(12)]
    assert flags == [False] * 11 + [True]


def test_terminated_and_options():
    env = ProcessControlGymEnv("paper_machine", settle_steps=2, epsilon=0.05)
    obs, info = env.reset(options={"y0": [5.0], "y_set": [5.0]})
    assert obs.tolist() == [5.0, 5.0]
    _, r, term, trunc, _ = env.step(np.array([40.0]))
    assert (r, term, trunc) == (5.0, False, False)
    _, _, term, _, _ = env.step(np.array([40.0]))
    assert term


def test_any_plant():
    plant = LTIPlant([[0.9]], [[0.2]], [[1.0]], dt=0.5, u_bounds=(-1, 1), y_bounds=(-2, 2))
    env = ProcessControlGymEnv(plant, setpoints=[-1.0, 0.0, 1.0])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        check_env(env, skip_render_check=True)
    with pytest.raises(ValueError, match="batch_size"):
        ProcessControlGymEnv(plant, batch_size=[2])


def test_the_version_is_written_once_and_the_package_is_typed():
    """pyproject.toml reads the version from ``torchrl_pc.__version__`` (the installed
    metadata agrees), and ``py.typed`` ships with the package (PEP 561)."""
    import importlib.metadata
    import importlib.resources
    import tomllib

    from conftest import ROOT

    project = tomllib.loads((ROOT / "pyproject.toml").read_text())
    assert "version" not in project["project"] and "version" in project["project"]["dynamic"]
    assert importlib.metadata.version("torchrl-pc") == torchrl_pc.__version__
    assert (importlib.resources.files("torchrl_pc") / "py.typed").is_file()
    assert "py.typed" in project["tool"]["setuptools"]["package-data"]["torchrl_pc"]
