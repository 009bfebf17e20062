"""Gymnasium view of :class:`ProcessControlEnv`: one plant, numpy in and out.

This is a thin adapter over the same plant, reward and episode logic (a
``ProcessControlEnv`` with ``batch_size=[1]``), not a second implementation.
``reset(seed=...)`` reseeds the env's generator, and ``truncated`` is set at
``max_steps`` by the env itself (no ``TimeLimit`` wrapper needed).
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import torch
from tensordict import TensorDict

from torchrl_pc.envs.process_control import ProcessControlEnv
from torchrl_pc.gym_registry import GYM_IDS, register_gym_envs
from torchrl_pc.plants.registry import make_plant
from torchrl_pc.plants.lti import LTIPlant
from torchrl_pc.validation import ValidationError

__all__ = ["ProcessControlGymEnv", "register_gym_envs", "GYM_IDS"]


class ProcessControlGymEnv(gym.Env):
    """A gymnasium ``Env`` for one copy of an LTI plant.

    Parameters
    ----------
    plant : LTIPlant or str
        A plant, or a catalogue name (``"paper_machine"``, ``"distillation_column"``).
    **env_kwargs
        Any keyword of :class:`ProcessControlEnv` except ``batch_size``.

    Examples
    --------
    >>> import gymnasium as gym, torchrl_pc
    >>> env = gym.make("torchrl_pc/PaperMachine-v0")
    >>> obs, info = env.reset(seed=0)
    >>> obs.shape
    (2,)
    """

    metadata = {"render_modes": []}

    def __init__(self, plant: LTIPlant | str = "paper_machine", **env_kwargs):
        if "batch_size" in env_kwargs:
            raise ValidationError("a gymnasium env holds one plant: do not pass batch_size")
        if isinstance(plant, str):
            plant = make_plant(plant)
        self.env = ProcessControlEnv(plant, batch_size=[1], **env_kwargs)
        low = self.env.u_box.low.numpy().astype(np.float32)
        high = self.env.u_box.high.numpy().astype(np.float32)
        self.action_space = gym.spaces.Box(low=low, high=high, dtype=np.float32)
        self.observation_space = gym.spaces.Box(
            low=-np.inf, high=np.inf, shape=(self.env.obs_dim,), dtype=np.float32
        )
        self._td = None

    @staticmethod
    def _info(td) -> dict:
        return {
            "y": td["y"][0].numpy().copy(),
            "y_set": td["y_set"][0].numpy().copy(),
            "u": td["u"][0].numpy().copy(),
            "clipped": bool(td["clipped"][0, 0]),
        }

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is not None:
            self.env.set_seed(int(seed), static_seed=True)
        options = options or {}
        src = {
            k_out: torch.as_tensor(options[k_in], dtype=torch.float64).reshape(1, -1)
            for k_in, k_out in (("y0", "y0"), ("y_set", "y_set0"))
            if k_in in options
        }
        td = self.env.reset(TensorDict(src, batch_size=[1]) if src else None)
        self._td = td
        return td["observation"][0].numpy().copy(), self._info(td)

    def step(self, action):
        if self._td is None:
            raise RuntimeError("call reset() before step()")
        a = torch.as_tensor(np.asarray(action, dtype=np.float32).reshape(1, -1))
        td = self._td.empty()
        td.set("action", a)
        nxt = self.env.step(td)["next"]
        self._td = nxt
        obs = nxt["observation"][0].numpy().copy()
        return (
            obs,
            float(nxt["reward"][0, 0]),
            bool(nxt["terminated"][0, 0]),
            bool(nxt["truncated"][0, 0]),
            self._info(nxt),
        )
