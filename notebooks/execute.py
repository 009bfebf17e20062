"""Execute notebooks in place, saving their outputs.

`python notebooks/execute.py notebooks/ablations.ipynb`.

Budgets for the ablations come from the environment: ABLATION_SEEDS, ABLATION_BUDGET_S.
The saved outputs name no machine's paths: the ablations' temporary output folder is
written as ``<ABLATION_OUT>``.
"""

import re
import sys
import tempfile
from pathlib import Path

import nbformat
from nbclient import NotebookClient

TEMP_OUT = re.compile(re.escape(tempfile.gettempdir()) + r"/ablations-[^/\s]+")


def scrub(nb) -> None:
    """Replace the temporary output folder in every saved stream output."""
    for cell in nb.cells:
        for out in cell.get("outputs", []):
            if "text" in out:
                out["text"] = TEMP_OUT.sub("<ABLATION_OUT>", out["text"])


if __name__ == "__main__":
    for arg in sys.argv[1:]:
        path = Path(arg)
        nb = nbformat.read(path, as_version=4)
        NotebookClient(
            nb,
            timeout=None,
            kernel_name="python3",
            resources={"metadata": {"path": str(path.parent)}},
        ).execute()
        scrub(nb)
        nbformat.write(nb, path)
        print(f"executed {path}")
