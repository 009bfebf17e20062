"""Atomic checkpoints that load with ``torch.load(..., weights_only=True)``.

Everything is stored as tensors and plain containers (what
:meth:`torchrl_pc.training.run.TrainingRun.state_dict` gathers: network and
optimiser state dicts, the replay buffer's storage and priorities, the env's state
and generator, the collector's carried tensordict, the RNGs and counters).
"""

from __future__ import annotations

from pathlib import Path

import torch

from torchrl_pc.atomic import atomic_save
from torchrl_pc.validation import ValidationError

__all__ = ["save_checkpoint", "load_checkpoint", "upgrade_checkpoint"]


def save_checkpoint(path: str | Path, payload: dict) -> None:
    """Save a checkpoint dict atomically (``torch.save`` through a temporary file)."""
    atomic_save(payload, path)


def load_checkpoint(path: str | Path, *, key: str = "checkpoint", mmap: bool = False) -> dict:
    """Load ``checkpoint.pt`` (or a run directory's) with ``weights_only=True``.

    ``key`` names the setting the path came from (``resume``, ``init_from``) in the
    ``ValueError`` raised when there is no checkpoint there or it cannot be read
    (truncated, corrupted, or not a checkpoint). ``mmap`` maps the tensors instead of
    reading them: for a look at the config and counters without reading the replay memory.
    """
    given = Path(path)
    path = given / "checkpoint.pt" if given.is_dir() else given
    if not path.is_file():
        why = "the directory has none" if given.is_dir() else "no such file or directory"
        raise ValidationError(
            f"{key}={given}: no checkpoint.pt there ({why}); give the run directory of a "
            "training run, or its checkpoint.pt"
        )
    try:
        state = torch.load(path, weights_only=True, map_location="cpu", mmap=mmap)
    except Exception as err:  # truncated zip, pickle garbage, unsafe objects
        raise ValidationError(
            f"{key}={given}: {path.name} cannot be read ({type(err).__name__}: "
            f"{str(err).splitlines()[0][:200]}); it is truncated, corrupted or not a checkpoint"
        ) from err
    if not isinstance(state, dict) or "actor" not in state:
        raise ValidationError(f"{key}={given}: {path.name} cannot be read as a training checkpoint")
    return state


def upgrade_checkpoint(state: dict) -> dict:
    """A checkpoint of an earlier layout in this release's (every layout change in one place;
    a checkpoint too old to upgrade raises ``KeyError`` naming what it lacks).

    - Before the run was made of parts with hooks (0.1.0 and earlier), the solve history,
      the kept actor and the history's row count were top-level entries (``solve``,
      ``best_actor``, ``history_rows``) and the exploration cap a counter (``sigma_cap``);
      they are now the hooks' (``hooks["solve"]``, ``hooks["metrics"]``) and the
      collection's (``exploration``).
    """
    if "hooks" in state:
        return state
    if "history_rows" not in state:
        raise KeyError("history_rows (an older layout)")
    state = dict(state)
    state["hooks"] = {
        "solve": {"tracker": state.pop("solve"), "kept_actor": state.pop("best_actor")},
        "metrics": {"history_rows": state.pop("history_rows")},
    }
    counters = dict(state["counters"])
    state["exploration"] = {"sigma_cap": counters.pop("sigma_cap")}
    state["counters"] = counters
    return state
