"""Experiment loggers from ``torchrl.record.loggers``; wandb runs offline by default.

``logger.backend``: ``wandb`` (default, ``mode: offline`` so nothing needs an
account; upload later with ``wandb sync <run_dir>/wandb/offline-run-*``),
``csv``, ``tensorboard`` or ``none``.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path

from torchrl.record.loggers import get_logger

from torchrl_pc.training.config import LoggerConfig, make_config

__all__ = ["make_logger", "log_figure"]


def existing_wandb_id(run_dir: Path) -> str | None:
    """The id of the wandb run a training run wrote under ``run_dir/wandb`` (or None)."""
    runs = sorted(Path(run_dir).glob("wandb/*-run-*"))
    return runs[-1].name.rsplit("-", 1)[-1] if runs else None


def make_logger(
    cfg: LoggerConfig | Mapping,
    run_dir: Path,
    full_cfg: Mapping | None = None,
    *,
    wandb_id: str | None = None,
):
    """A TorchRL logger writing under ``run_dir`` (``None`` for ``backend: none``).

    ``cfg`` is the ``logger`` section (a mapping is validated as one). ``wandb_id``
    continues an existing wandb run (the evaluation adds its figures and tables to the
    training run's own wandb run).
    """
    if not isinstance(cfg, LoggerConfig):
        cfg = make_config({"logger": dict(cfg)}).logger
    backend, exp_name = cfg.backend, cfg.exp_name
    if backend == "none":
        return None
    if backend == "wandb":
        mode = cfg.mode
        os.environ.setdefault("WANDB_SILENT", "true")
        # Pass the mode to wandb itself: torchrl's `offline=True` sets the legacy
        # WANDB_MODE=dryrun, which current wandb no longer treats as offline.
        os.environ["WANDB_MODE"] = mode
        logger = get_logger(
            "wandb",
            logger_name=str(run_dir),
            experiment_name=exp_name,
            wandb_kwargs={
                "offline": False,
                "project": cfg.project,
                "config": dict(full_cfg or {}),
                "mode": mode,
                "log_env_packages": False,
                "id": wandb_id,
                "group": cfg.group,
            },
        )
        return logger
    return get_logger(backend, logger_name=str(run_dir / "logs"), experiment_name=exp_name)


def log_figure(logger, name: str, fig, step: int, run_dir: Path) -> None:
    """Log a matplotlib figure: a wandb image, a tensorboard figure, or a PNG for csv."""
    kind = type(logger).__name__
    if kind == "WandbLogger":
        import wandb

        logger.experiment.log({name: wandb.Image(fig), "frames": step})
    elif kind == "TensorboardLogger":
        logger.experiment.add_figure(name, fig, global_step=step)
    else:
        out = Path(run_dir) / "figures"
        out.mkdir(parents=True, exist_ok=True)
        fig.savefig(out / f"{name.replace('/', '_')}_{step:08d}.png", dpi=80)
