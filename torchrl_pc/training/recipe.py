"""What a training recipe does with its hydra config: validate, pick the run directory,
train, say where the run is (and how to resume it after a signal)."""

from __future__ import annotations

import json
import signal
import sys
from collections.abc import Sequence
from pathlib import Path

from omegaconf import OmegaConf

from torchrl_pc.training.checkpoint import load_checkpoint
from torchrl_pc.training.config import TrainConfig, make_config
from torchrl_pc.training.export import CONTROLLER_FILE, ONNX_FILE, POLICY_FILE
from torchrl_pc.training.loop import train

__all__ = ["compose_recipe", "run_recipe", "resumed_config"]


def compose_recipe(name: str, overrides: Sequence[str] = (), *, config_dir: str | Path):
    """The config ``python recipes/<name>.py <overrides>`` trains with, as a ``DictConfig``.

    For code that trains outside the recipe scripts (benchmarks, sweeps, notebooks):
    ``config_dir`` is the recipes' ``config`` folder. Inside a running hydra app (a recipe
    script) hydra's own search path is used instead and ``config_dir`` is not read.

    Examples
    --------
    >>> from pathlib import Path
    >>> import torchrl_pc
    >>> config_dir = Path(torchrl_pc.__file__).parents[1] / "recipes" / "config"
    >>> cfg = compose_recipe("ddpg_siso", ["loss.gamma=0.95"], config_dir=config_dir)
    >>> cfg.loss.gamma, cfg.plant.name
    (0.95, 'paper_machine')
    """
    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    if GlobalHydra.instance().is_initialized():
        return compose(config_name=name, overrides=list(overrides))
    with initialize_config_dir(version_base="1.3", config_dir=str(Path(config_dir).resolve())):
        return compose(config_name=name, overrides=list(overrides))


def resumed_config(cfg, overrides: list[str]) -> TrainConfig:
    """The config of a resumed run: the checkpoint's own, with ``overrides`` on top.

    ``resume=<run_dir>`` alone therefore continues the run as it was configured;
    ``resume=<run_dir> collector.total_frames=400000`` extends it. Only ``key=value``
    overrides apply (a ``preset=`` choice is already in the saved values).
    """
    saved = load_checkpoint(cfg.resume, key="resume")["config"]
    dotlist = [o.lstrip("+") for o in overrides if "=" in o and not o.startswith(("~", "preset="))]
    merged = OmegaConf.merge(OmegaConf.create(saved), OmegaConf.from_dotlist(dotlist))
    return make_config(OmegaConf.to_container(merged))


def run_recipe(cfg) -> dict:
    """Train from a composed recipe config and print where the run's files are.

    The config is validated before anything is built; with ``resume`` it is the
    checkpoint's own, with this command line's overrides on top. The run directory
    is ``run_dir`` if set, else the resumed run's directory, else hydra's output
    directory. A run stopped by SIGINT or SIGTERM exits with 128 + the signal's
    number after saving, and prints the command that resumes it.
    """
    from hydra.core.hydra_config import HydraConfig

    hydra_cfg = HydraConfig.get()
    cfg = resumed_config(cfg, list(hydra_cfg.overrides.task)) if cfg.resume else make_config(cfg)
    if cfg.run_dir:
        run_dir = Path(cfg.run_dir)
    elif cfg.resume:
        r = Path(cfg.resume)
        run_dir = r.parent if r.is_file() else r
    else:
        run_dir = Path(hydra_cfg.runtime.output_dir)
    if cfg.relearn.model_based:  # online re-learning on an identified model
        from torchrl_pc.training.relearn import relearn

        summary = relearn(cfg, run_dir)
        print(f"re-learned in {summary['plant_seconds']:g} {summary['time_unit']} of plant time")
    else:
        summary = train(cfg, run_dir)
    print(json.dumps({k: summary[k] for k in ("solved", "wall_time_s", "frames", "updates")}))
    print(f"run directory: {run_dir}")
    print(f"summary:       {run_dir / 'summary.json'}")
    print(f"policy:        {run_dir / POLICY_FILE} (and {ONNX_FILE})")
    if (run_dir / CONTROLLER_FILE).is_file():
        print(f"controller:    {run_dir / CONTROLLER_FILE} (torchrl_pc.deploy.Controller)")
    if summary["stop_reason"] == "interrupted":
        name = summary["signal"]
        print(
            f"interrupted by {name} at {summary['total_frames']} frames; checkpoint saved. "
            f"Resume with: python {sys.argv[0]} resume={run_dir}",
            file=sys.stderr,
        )
        raise SystemExit(128 + int(getattr(signal, name)))
    return summary
