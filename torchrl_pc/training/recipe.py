"""What a training recipe does with its hydra config: validate, pick the run directory,
train, say where the run is (and how to resume it after a signal)."""

from __future__ import annotations

import json
import signal
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from omegaconf import OmegaConf

from torchrl_pc.training.config import make_config
from torchrl_pc.run_record import CONTROLLER_FILE, ONNX_FILE, POLICY_FILE
from torchrl_pc.training.loop import TrainingInterrupted, train
from torchrl_pc.training.resume import resumable_keys, resumed_config
from torchrl_pc.validation import ValidationError

__all__ = ["compose_recipe", "run_recipe", "resume_changes", "default_run_dir"]


#: The recipes' config groups (a choice of one is not a key a resume may change).
_GROUPS = ("plant", "preset")


def compose_recipe(
    name: str, overrides: Sequence[str] = (), *, config_dir: str | Path | None = None
):
    """The config ``torchrl-pc train <overrides>`` (``name="ddpg_siso"``) trains with, as a
    ``DictConfig``.

    For code that trains outside the recipe commands (benchmarks, sweeps, notebooks):
    ``config_dir`` is a folder of recipe configs, by default the package's own
    (:data:`torchrl_pc.recipes.CONFIG_DIR`). Inside a running hydra app (a recipe command)
    hydra's own search path is used instead and ``config_dir`` is not read.

    Examples
    --------
    >>> cfg = compose_recipe("ddpg_siso", ["loss.gamma=0.95"])
    >>> cfg.loss.gamma, cfg.plant.name
    (0.95, 'paper_machine')
    """
    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    if GlobalHydra.instance().is_initialized():
        return compose(config_name=name, overrides=list(overrides))
    from torchrl_pc.recipes import CONFIG_DIR

    config_dir = Path(CONFIG_DIR if config_dir is None else config_dir).resolve()
    with initialize_config_dir(version_base="1.3", config_dir=str(config_dir)):
        return compose(config_name=name, overrides=list(overrides))


def resume_changes(cfg, overrides: Sequence[str]) -> dict:
    """The keys this command line sets for a resume, with the values hydra composed.

    A config group choice (``preset=``, ``plant=``) or a deletion (``~key``) is refused
    naming it: a resume keeps the run's config, and only
    :data:`~torchrl_pc.training.resume.RESUMABLE` keys may change.
    """
    changes = OmegaConf.create({})
    for override in overrides:
        key, sep, _ = override.lstrip("+").partition("=")
        if override.startswith("~") or not sep or "." not in key and key in _GROUPS:
            raise ValidationError(
                f"{override}: a resume keeps the run's config (a resume may change "
                f"{resumable_keys()}); to train a new run from its networks with it: "
                f"init_from={cfg.resume} {override}"
            )
        node = OmegaConf.select(cfg, key)
        OmegaConf.update(changes, key, node, force_add=True)
    return OmegaConf.to_container(changes, resolve=True)


def default_run_dir(root: str | Path = "outputs") -> Path:
    """A new ``<root>/<date>/<time>`` directory name (``-1``, ``-2`` ... if taken)."""
    base = Path(root) / time.strftime("%Y-%m-%d") / time.strftime("%H-%M-%S")
    path, k = base, 0
    while path.exists():
        k += 1
        path = base.with_name(f"{base.name}-{k}")
    return path


def _command() -> str:
    """How this recipe was started: ``torchrl-pc train`` or ``python recipes/<name>.py``."""
    prog = sys.argv[0]
    return prog if prog.startswith("torchrl-pc") else f"python {prog}"


def run_recipe(cfg) -> dict:
    """Train from a composed recipe config and print where the run's files are.

    The config is validated before anything is written; with ``resume`` it is the
    checkpoint's own, with this command line's resumable keys on top
    (:func:`resume_changes`), and the run continues in the resumed directory. Else the
    run directory is ``run_dir`` if set, or a new ``outputs/<date>/<time>``. A run
    stopped by SIGINT or SIGTERM exits with 128 + the signal's number after saving, and
    prints the command that resumes it.
    """
    from hydra.core.hydra_config import HydraConfig

    if cfg.resume:  # the run's own config and directory, with the resumable keys given
        cfg = resumed_config(cfg.resume, resume_changes(cfg, HydraConfig.get().overrides.task))
        run_dir = Path(cfg.run_dir)
    else:
        cfg = make_config(cfg)
        run_dir = Path(cfg.run_dir) if cfg.run_dir else default_run_dir()
    try:
        if cfg.relearn.model_based:  # online re-learning on an identified model
            from torchrl_pc.training.relearn import relearn

            summary = relearn(cfg, run_dir)
            print(
                f"re-learned in {summary['plant_seconds']:g} {summary['time_unit']} of plant time"
            )
        else:
            summary = train(cfg, run_dir)
    except TrainingInterrupted as stop:
        _say_interrupted(stop, run_dir)
    print(json.dumps({k: summary[k] for k in ("solved", "wall_time_s", "frames", "updates")}))
    print(f"run directory: {run_dir}")
    print(f"summary:       {run_dir / 'summary.json'}")
    onnx = f" (and {ONNX_FILE})" if (run_dir / ONNX_FILE).is_file() else " (export.onnx=false)"
    print(f"policy:        {run_dir / POLICY_FILE}{onnx}")
    if (run_dir / CONTROLLER_FILE).is_file():
        print(f"controller:    {run_dir / CONTROLLER_FILE} (torchrl_pc.deploy.Controller)")
    return summary


def _say_interrupted(stop: TrainingInterrupted, run_dir: Path):
    """Say where the interrupted run is saved and how to go on; exit 128 + the signal."""
    frames = stop.summary["total_frames"]
    if stop.run_dir == run_dir:
        hint = f"Resume with: {_command()} resume={run_dir}"
    else:  # a run inside re-learning (a round's model): it resumes, re-learning does not
        hint = f"re-learning has no resume: run the command again ({stop.run_dir} resumes alone)"
    print(
        f"interrupted by {stop.signal} at {frames} frames; checkpoint saved. {hint}",
        file=sys.stderr,
    )
    raise SystemExit(128 + int(getattr(signal, stop.signal)))
