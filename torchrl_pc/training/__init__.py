"""Training: the typed config, builders, the run's phases and hooks, the loop, checkpoints, export.

The names below load on first use, so importing one module of this package (the config
reference of ``torchrl-pc keys``, say) does not import the collectors and the loop.
"""

from torchrl_pc.lazy import lazy_names

#: Public name -> the module that defines it (loaded on first access).
_LAZY = {
    "TrainConfig": "torchrl_pc.training.config",
    "make_config": "torchrl_pc.training.config",
    "make_collector": "torchrl_pc.training.builders",
    "make_environment": "torchrl_pc.training.builders",
    "make_optimizers": "torchrl_pc.training.builders",
    "make_plant_from_config": "torchrl_pc.training.builders",
    "make_replay_buffer": "torchrl_pc.training.builders",
    "atomic_save": "torchrl_pc.atomic",
    "load_checkpoint": "torchrl_pc.training.checkpoint",
    "export_policy": "torchrl_pc.training.export",
    "load_policy": "torchrl_pc.run_record",
    "train": "torchrl_pc.training.loop",
    "TrainingInterrupted": "torchrl_pc.training.loop",
    "compose_recipe": "torchrl_pc.training.recipe",
    "TrainingRun": "torchrl_pc.training.run",
    "Hook": "torchrl_pc.training.hooks",
}

__all__ = list(_LAZY)


__getattr__, __dir__ = lazy_names(__name__, _LAZY)
