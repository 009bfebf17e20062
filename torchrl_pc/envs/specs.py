"""The specs of :class:`~torchrl_pc.envs.ProcessControlEnv`: what its tensordicts hold.

The action ``[N, n_u]`` float32 in the input box; the observation ``[N, obs_dim]`` float32
(:mod:`torchrl_pc.envs.observation`) beside the float64 plant entries ``y`` (noise-free),
``y_measured``, ``y_set`` and ``u`` (the input applied), the flags ``clipped`` (the action
left the input box) and ``is_init`` (the first step of an episode), ``step_count``, and with
a family the drawn ``plant_gain``, ``plant_time`` and ``plant_delay``; the reward
``[N, 1]`` float32; ``done``, ``terminated`` and ``truncated``.
"""

from __future__ import annotations

import torch
from torchrl.data import Bounded, Categorical, Composite, Unbounded

__all__ = ["env_specs"]

_F64 = torch.float64


def env_specs(n: int, n_y: int, n_u: int, obs_dim: int, u_box, *, family: bool, device) -> dict:
    """``{"action_spec", "observation_spec", "reward_spec", "done_spec"}`` of ``n`` copies."""
    dev = device
    f64 = lambda w: Unbounded(shape=(n, w), dtype=_F64, device=dev)  # noqa: E731
    flag = lambda: Categorical(2, shape=(n, 1), dtype=torch.bool, device=dev)  # noqa: E731
    observation = Composite(
        observation=Unbounded(shape=(n, obs_dim), dtype=torch.float32, device=dev),
        y=f64(n_y),
        y_measured=f64(n_y),
        y_set=f64(n_y),
        u=f64(n_u),
        clipped=flag(),
        step_count=Unbounded(shape=(n, 1), dtype=torch.int64, device=dev),
        is_init=flag(),
        shape=(n,),
        device=dev,
    )
    if family:
        observation["plant_gain"] = f64(n_u)
        observation["plant_time"] = f64(1)
        observation["plant_delay"] = Unbounded(shape=(n, n_u), dtype=torch.int64, device=dev)
    return {
        "action_spec": Bounded(
            low=u_box.low.float().expand(n, n_u),
            high=u_box.high.float().expand(n, n_u),
            shape=(n, n_u),
            dtype=torch.float32,
            device=dev,
        ),
        "observation_spec": observation,
        "reward_spec": Unbounded(shape=(n, 1), dtype=torch.float32, device=dev),
        "done_spec": Composite(
            done=flag(), terminated=flag(), truncated=flag(), shape=(n,), device=dev
        ),
    }
