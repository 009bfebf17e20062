"""Files a reader never sees half of: written to a temporary name beside the target, then
renamed over it (``os.replace``, atomic on one file system).

Checkpoints (:mod:`torchrl_pc.training.checkpoint`), exported policies
(:mod:`torchrl_pc.training.export`) and the run record
(:mod:`torchrl_pc.run_record`) are all written this way, so a kill at any moment
leaves the previous file or the new one, never a torn one.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import torch

__all__ = ["atomic_save", "atomic_write_text"]


def atomic_save(obj, path: str | Path, *, saver=torch.save) -> None:
    """Write ``obj`` to ``path`` through a temporary file and an atomic rename."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(
        dir=path.parent, prefix=f".{path.name}.", suffix=f".tmp{path.suffix}"
    )
    os.close(fd)
    try:
        saver(obj, tmp)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def atomic_write_text(path: str | Path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file and an atomic rename."""
    atomic_save(text, path, saver=lambda t, tmp: Path(tmp).write_text(t))
