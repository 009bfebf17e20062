"""Execute notebooks in place, saving their outputs.

`python notebooks/execute.py notebooks/ablations.ipynb`.

Budgets for the ablations come from the environment: ABLATION_SEEDS, ABLATION_BUDGET_S.
"""

import sys
from pathlib import Path

import nbformat
from nbclient import NotebookClient

for arg in sys.argv[1:]:
    path = Path(arg)
    nb = nbformat.read(path, as_version=4)
    NotebookClient(
        nb, timeout=None, kernel_name="python3", resources={"metadata": {"path": str(path.parent)}}
    ).execute()
    nbformat.write(nb, path)
    print(f"executed {path}")
