"""Training: config-driven builders, the loop, checkpoints, export and logging."""

from torchrl_pc.training.builders import (
    agent_config,
    make_collector,
    make_environment,
    make_optimizers,
    make_plant_from_config,
    make_replay_buffer,
)
from torchrl_pc.training.checkpoint import atomic_save, load_checkpoint
from torchrl_pc.training.export import export_policy, load_policy
from torchrl_pc.training.loop import train

__all__ = [
    "agent_config",
    "make_collector",
    "make_environment",
    "make_optimizers",
    "make_plant_from_config",
    "make_replay_buffer",
    "atomic_save",
    "load_checkpoint",
    "export_policy",
    "load_policy",
    "train",
]
