"""What a benchmark's results file records about the run that wrote it: the command, the
commit, the date, the machine's cores and architecture, and the torch version."""

from __future__ import annotations

import os
import platform
import subprocess
import sys
from datetime import date


def commit() -> str:
    """The checkout's short commit hash, or ``"unknown"`` outside a git checkout."""
    try:
        out = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, check=True
        )
        return out.stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def stamp(script: str) -> dict:
    """The provenance entries of a results file written by ``benchmarks/<script>``."""
    import torch

    return {
        "command": " ".join(["python", f"benchmarks/{script}", *sys.argv[1:]]),
        "commit": commit(),
        "date": date.today().isoformat(),
        "cores": os.cpu_count(),
        "machine": platform.machine(),
        "torch": torch.__version__,
    }
