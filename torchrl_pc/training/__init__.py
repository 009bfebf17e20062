"""Training: the typed config, builders, the run's phases, the loop, checkpoints, export."""

from torchrl_pc.training.builders import (
    make_collector,
    make_environment,
    make_optimizers,
    make_plant_from_config,
    make_replay_buffer,
)
from torchrl_pc.training.checkpoint import atomic_save, load_checkpoint
from torchrl_pc.training.config import TrainConfig, make_config
from torchrl_pc.training.export import export_policy, load_policy
from torchrl_pc.training.loop import train
from torchrl_pc.training.recipe import compose_recipe
from torchrl_pc.training.run import TrainingRun

__all__ = [
    "TrainConfig",
    "make_config",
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
    "compose_recipe",
    "TrainingRun",
]
