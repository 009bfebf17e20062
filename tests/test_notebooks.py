"""The notebooks run: each is executed on a tiny budget (one seed, seconds per run)."""

from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient

from conftest import ROOT

NOTEBOOKS = sorted((ROOT / "notebooks").glob("*.ipynb"))


@pytest.mark.slow
@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_notebook_executes(path: Path, monkeypatch):
    monkeypatch.setenv("ABLATION_SEEDS", "0")
    monkeypatch.setenv("ABLATION_BUDGET_S", "2")
    monkeypatch.setenv("ABLATION_EVAL_EVERY", "512")
    monkeypatch.setenv("TORCHRL_PC_ROOT", str(ROOT))
    monkeypatch.setenv("WANDB_MODE", "offline")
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
    assert "| variant |" in outputs or path.name != "ablations.ipynb"
