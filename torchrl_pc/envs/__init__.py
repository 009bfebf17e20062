"""Environments: the batched TorchRL env, rewards, setpoints, and the gymnasium adapter."""

from torchrl_pc.envs.disturbances import LoadDisturbance, RandomWalkLoad
from torchrl_pc.envs.gym_adapter import GYM_IDS, ProcessControlGymEnv, register_gym_envs
from torchrl_pc.envs.process_control import ProcessControlEnv, state_history
from torchrl_pc.envs.rewards import REWARDS, compute_reward
from torchrl_pc.envs.setpoints import (
    FiniteSetpoints,
    ReachableSetpoints,
    SetpointSchedule,
    UniformSetpoints,
    make_sampler,
)

__all__ = [
    "ProcessControlEnv",
    "state_history",
    "LoadDisturbance",
    "RandomWalkLoad",
    "ProcessControlGymEnv",
    "register_gym_envs",
    "GYM_IDS",
    "REWARDS",
    "compute_reward",
    "FiniteSetpoints",
    "UniformSetpoints",
    "ReachableSetpoints",
    "SetpointSchedule",
    "make_sampler",
]
