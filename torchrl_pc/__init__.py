"""torchrl-pc: deep reinforcement learning for process control, on TorchRL.

``import torchrl_pc`` registers the gymnasium ids ``torchrl_pc/PaperMachine-v0``,
``torchrl_pc/DistillationColumn-v0``, ``torchrl_pc/IntegratingLevel-v0`` and
``torchrl_pc/UnstableReactor-v0``. The names below load on first use, so
``import torchrl_pc.deploy`` (the plant-side controller) imports no torch.
"""

from torchrl_pc.gym_registry import register_gym_envs
from torchrl_pc.lazy import lazy_names

__version__ = "0.1.0"  # the package version (pyproject.toml reads it)

register_gym_envs()

#: Public name -> the module that defines it (loaded on first access).
_LAZY = {
    "LTIPlant": "torchrl_pc.plants",
    "paper_machine": "torchrl_pc.plants",
    "distillation_column": "torchrl_pc.plants",
    "make_plant": "torchrl_pc.plants",
    "ProcessControlEnv": "torchrl_pc.envs",
    "ProcessControlGymEnv": "torchrl_pc.envs",
}

__all__ = [*_LAZY, "register_gym_envs", "__version__"]


__getattr__, __dir__ = lazy_names(__name__, _LAZY)
