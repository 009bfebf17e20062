import os
from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir

import torchrl_pc.training.config  # noqa: F401  (registers the schema with hydra)

ROOT = Path(__file__).resolve().parents[1]
CONFIG_DIR = ROOT / "recipes" / "config"

os.environ.setdefault("WANDB_MODE", "offline")
os.environ.setdefault("WANDB_SILENT", "true")


@pytest.fixture
def make_cfg():
    """Compose a recipe config with overrides, as `python recipes/<name>.py k=v` would."""

    def _make(*overrides, name="ddpg_siso"):
        with initialize_config_dir(version_base="1.3", config_dir=str(CONFIG_DIR)):
            return compose(config_name=name, overrides=list(overrides))

    return _make
