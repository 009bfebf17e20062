"""What a benchmark's results file records about the run that wrote it: the command, the
commit (and whether the measured code had uncommitted changes), the date, the machine's
cores and architecture, and the torch and torchrl versions; :func:`write_results` writes
such a file with the tables its docs page shows (``tools/results_pages.py`` renders them
into the page, so no table is copied by hand)."""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
from datetime import date
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]  # git runs here, whatever the caller's directory


def commit(checkout=ROOT) -> str:
    """The short commit hash of ``checkout`` (this one), or ``"unknown"`` outside a git
    checkout."""
    try:
        out = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"],
            capture_output=True,
            text=True,
            check=True,
            cwd=checkout,
        )
        return out.stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def dirty(paths) -> bool:
    """Whether ``paths`` have uncommitted changes (False outside a git checkout)."""
    try:
        out = subprocess.run(
            ["git", "status", "--porcelain", "--", *paths],
            capture_output=True,
            text=True,
            check=True,
            cwd=ROOT,
        )
        return bool(out.stdout.strip())
    except (OSError, subprocess.CalledProcessError):
        return False


#: The file of a study's finished run that names the commit which trained it.
TRAINED_ON = "trained_on.txt"


def mark_trained(run_dir) -> None:
    """Record in ``run_dir`` (a run a study just trained) the commit that trained it."""
    (Path(run_dir) / TRAINED_ON).write_text(commit() + "\n")


def reusable(run_dir) -> bool:
    """Whether a study may reuse the finished run in ``run_dir`` instead of training it
    again: its ``summary.json`` is there and it was trained on this checkout's commit
    (:func:`mark_trained`). A run of another commit, or of no recorded one, measured other
    code; reused, its numbers would go out under this commit's name."""
    run_dir = Path(run_dir)
    marker = run_dir / TRAINED_ON
    return (
        (run_dir / "summary.json").is_file()
        and marker.is_file()
        and marker.read_text().strip() == commit()
    )


#: The entries of a results file's ``provenance``.
KEYS = ("command", "commit", "date", "cores", "machine", "torch", "torchrl", "dirty")


def stamp(script: str, command: str | None = None) -> dict:
    """The provenance entries of a results file written by ``benchmarks/<script>`` (or by
    ``command``, where the run was not started as that script)."""
    import torch
    import torchrl

    return {
        "command": command or " ".join(["python", f"benchmarks/{script}", *sys.argv[1:]]),
        "commit": commit(),
        "date": date.today().isoformat(),
        "cores": os.cpu_count(),
        "machine": platform.machine(),
        "torch": torch.__version__,
        "torchrl": torchrl.__version__,
    }


def write_results(
    path, script: str, tables: dict, *, data=None, measures=None, command=None, recorded=None
) -> None:
    """Write the results file ``path`` of a run of ``benchmarks/<script>``.

    ``tables`` maps a table's name to ``{"columns": [...], "rows": [[...], ...]}`` (cells
    as the page shows them) and optionally ``"notes"`` (lines under it); ``data`` holds the
    raw numbers; ``measures`` the paths whose code the numbers measured (default: the
    package and the script), from which ``tools/results_pages.py`` decides staleness;
    ``command`` the command that ran it, where it is not ``python benchmarks/<script>``;
    ``recorded`` the provenance of an earlier run whose recorded numbers the tables are
    rendered from (its commit, date and versions, not this process's; an entry it did not
    record stays ``None``, never guessed).
    """
    measures = list(measures or ["torchrl_pc", f"benchmarks/{script}"])
    out = {
        "provenance": (
            {k: recorded.get(k) for k in KEYS}
            if recorded is not None
            else {**stamp(script, command), "dirty": dirty(measures)}
        ),
        "measures": measures,
        "tables": tables,
        "data": data,
    }
    with open(path, "w") as f:
        json.dump(out, f, indent=1, sort_keys=False)
        f.write("\n")
