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
from torchrl_pc.validation import ValidationError

__all__ = ["make_logger", "logger_kind", "log_figure", "log_report", "finish_logger"]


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


_KINDS = {"WandbLogger": "wandb", "TensorboardLogger": "tensorboard", "CSVLogger": "csv"}


def logger_kind(logger) -> str:
    """``"wandb"``, ``"tensorboard"``, ``"csv"`` or ``"none"`` (``None``): the one place
    that tells TorchRL's loggers apart."""
    if logger is None:
        return "none"
    try:
        return _KINDS[type(logger).__name__]
    except KeyError:
        raise ValidationError(
            f"logger {type(logger).__name__}: not one of {sorted(_KINDS)} (make_logger's)"
        ) from None


def finish_logger(logger) -> None:
    """End the logger's run where it has one (wandb); nothing for the others."""
    if logger_kind(logger) == "wandb":
        logger.experiment.finish()


def log_report(logger, report_dir: Path, metrics: Mapping) -> None:
    """Log an evaluation report (``report_dir``, the ``metrics`` it holds): to wandb its
    figures and a table per scenario; csv and tensorboard keep the report's files."""
    if logger_kind(logger) != "wandb":
        return
    import wandb

    from torchrl_pc.evaluation.report import REPORT_METRICS

    for png in sorted(Path(report_dir).glob("*.png")):
        logger.experiment.log({f"report/{png.stem}": wandb.Image(str(png))})
    cols = ["controller"] + [h for _, h in REPORT_METRICS]
    for name, per in metrics.items():
        if name == "model_error":  # variant x controller: in report.md and its figure
            continue
        rows = [[c] + [s[k] for k, _ in REPORT_METRICS] for c, s in per.items()]
        logger.experiment.log({f"report/{name}_table": wandb.Table(columns=cols, data=rows)})


def log_figure(logger, name: str, fig, step: int, run_dir: Path) -> None:
    """Log a matplotlib figure: a wandb image, a tensorboard figure, or a PNG for csv."""
    kind = logger_kind(logger)
    if kind == "wandb":
        import wandb

        logger.experiment.log({name: wandb.Image(fig), "frames": step})
    elif kind == "tensorboard":
        logger.experiment.add_figure(name, fig, global_step=step)
    else:
        out = Path(run_dir) / "figures"
        out.mkdir(parents=True, exist_ok=True)
        fig.savefig(out / f"{name.replace('/', '_')}_{step:08d}.png", dpi=80)
