"""What a training recipe does with its hydra config: pick the run directory, train, report."""

from __future__ import annotations

import json
from pathlib import Path

from torchrl_pc.training.loop import train

__all__ = ["run_recipe"]


def run_recipe(cfg) -> dict:
    """Train from a composed recipe config and print where the run's files are.

    The run directory is ``cfg.run_dir`` if set, else the resumed run's directory
    (with ``resume``), else hydra's output directory.
    """
    if cfg.get("run_dir"):
        run_dir = Path(cfg.run_dir)
    elif cfg.get("resume"):
        r = Path(cfg.resume)
        run_dir = r.parent if r.is_file() else r
    else:
        from hydra.core.hydra_config import HydraConfig

        run_dir = Path(HydraConfig.get().runtime.output_dir)
    summary = train(cfg, run_dir)
    print(json.dumps({k: summary[k] for k in ("solved", "wall_time_s", "frames", "updates")}))
    print(f"run directory: {run_dir}")
    print(f"summary:       {run_dir / 'summary.json'}")
    print(f"policy:        {run_dir / 'policy.pt'}")
    return summary
