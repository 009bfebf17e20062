"""torchrl-pc: deep reinforcement learning for process control, on TorchRL.

``import torchrl_pc`` registers the gymnasium ids ``torchrl_pc/PaperMachine-v0``
and ``torchrl_pc/DistillationColumn-v0``.
"""

from torchrl_pc.envs import ProcessControlEnv, ProcessControlGymEnv, register_gym_envs
from torchrl_pc.plants import LTIPlant, distillation_column, make_plant, paper_machine

__version__ = "0.1.0"

register_gym_envs()

__all__ = [
    "LTIPlant",
    "paper_machine",
    "distillation_column",
    "make_plant",
    "ProcessControlEnv",
    "ProcessControlGymEnv",
    "register_gym_envs",
    "__version__",
]
