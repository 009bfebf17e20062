"""Environments: the batched TorchRL env, rewards, setpoints, and the gymnasium adapter.

The names below load on first use, so the rewards and setpoints are read without
importing torchrl.
"""

from torchrl_pc.lazy import lazy_names

#: Public name -> the module that defines it (loaded on first access).
_LAZY = {
    "ProcessControlEnv": "torchrl_pc.envs.process_control",
    "EnvConfig": "torchrl_pc.envs.config",
    "state_history": "torchrl_pc.envs.process_control",
    "LoadDisturbance": "torchrl_pc.envs.disturbances",
    "RandomWalkLoad": "torchrl_pc.envs.disturbances",
    "ProcessControlGymEnv": "torchrl_pc.envs.gym_adapter",
    "register_gym_envs": "torchrl_pc.envs.gym_adapter",
    "GYM_IDS": "torchrl_pc.envs.gym_adapter",
    "REWARDS": "torchrl_pc.envs.rewards",
    "compute_reward": "torchrl_pc.envs.rewards",
    "FiniteSetpoints": "torchrl_pc.envs.setpoints",
    "UniformSetpoints": "torchrl_pc.envs.setpoints",
    "ReachableSetpoints": "torchrl_pc.envs.setpoints",
    "SetpointSchedule": "torchrl_pc.envs.setpoints",
    "make_sampler": "torchrl_pc.envs.setpoints",
}

__all__ = list(_LAZY)


__getattr__, __dir__ = lazy_names(__name__, _LAZY)
