"""The notebooks run: each is executed on a tiny budget (one seed, seconds per run)."""

from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient

from conftest import ROOT

NOTEBOOKS = sorted((ROOT / "notebooks").glob("*.ipynb"))


@pytest.mark.slow
@pytest.mark.xdist_group("ray")  # its sweep starts Ray; test_sweep.py stops every Ray process
@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_notebook_executes(path: Path, monkeypatch, tmp_path):
    monkeypatch.setenv("ABLATION_SEEDS", "0")
    monkeypatch.setenv("ABLATION_ARMS_PER_INGREDIENT", "1")  # every arm composed, one run each
    monkeypatch.setenv("ABLATION_FRAMES", "512")
    monkeypatch.setenv("ABLATION_BUDGET_S", "30")
    monkeypatch.setenv("ABLATION_EVAL_EVERY", "512")  # one evaluation a trial, at its end
    monkeypatch.setenv("ABLATION_OUT", str(tmp_path))  # not a new folder in the temp dir
    monkeypatch.setenv("TORCHRL_PC_ROOT", str(ROOT))
    monkeypatch.setenv("WANDB_MODE", "offline")
    # a sweep without `sweep.address` starts a Ray of its own, though RAY_ADDRESS names a
    # cluster (as it does where a head node runs) that `ray.init` would otherwise join
    monkeypatch.setenv("RAY_ADDRESS", "127.0.0.1:1")
    nb = nbformat.read(path, as_version=4)
    NotebookClient(
        nb,
        timeout=600,
        kernel_name="python3",
        resources={"metadata": {"path": str(ROOT / "notebooks")}},
    ).execute()
    outputs = "".join(
        o.get("text", "") for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])
    )
    if path.name == "ablations.ipynb":  # every arm ran through the sweep and is tabled
        assert "errors: []" in outputs
        assert "20 trial configs of 20 arms compose; ran 9 arms" in outputs
        assert outputs.count("| journal hyperparameters (preset=paper) | ") == 1
        kinds = {k for c in nb.cells for o in c.get("outputs", []) for k in o.get("data", {})}
        assert "image/png" in kinds  # the learning curves
