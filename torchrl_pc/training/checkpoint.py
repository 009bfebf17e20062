"""Atomic checkpoints that load with ``torch.load(..., weights_only=True)``.

Everything is stored as tensors and plain containers: network and optimiser
state dicts, the replay buffer's storage and priorities, the env's state and
generator, the collector's carried tensordict, the global RNG, and counters.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import torch
from tensordict import TensorDict
from torchrl.data import TensorDictPrioritizedReplayBuffer

__all__ = ["atomic_save", "save_checkpoint", "load_checkpoint", "replay_state", "load_replay_state"]


def atomic_save(obj, path: str | Path, *, saver=torch.save) -> None:
    """Write ``obj`` to ``path`` through a temporary file and an atomic rename."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    try:
        saver(obj, tmp)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def replay_state(rb) -> dict:
    """Storage content, write cursor and (for PER) the priority trees as tensors."""
    storage = rb.storage
    n = len(storage)
    out = {"len": n, "cursor": int(rb._writer._cursor), "write_count": int(rb._writer._write_count)}
    if rb._rng is not None:
        out["rng"] = rb._rng.get_state()
    if n:
        out["data"] = storage._storage[:n].to_dict()
    if isinstance(rb, TensorDictPrioritizedReplayBuffer) and n:
        s = rb.sampler
        idx = torch.arange(n)
        out["sum_tree"] = torch.as_tensor(s._sum_tree[idx])
        out["min_tree"] = torch.as_tensor(s._min_tree[idx])
        mp = s._max_priority
        out["max_priority"] = [torch.as_tensor(v) for v in mp] if isinstance(mp, tuple) else mp
        out["beta"] = float(s._beta)
    return out


def load_replay_state(rb, state: dict) -> None:
    """Inverse of :func:`replay_state` on a freshly built, empty buffer of the same kind."""
    if "rng" in state and rb._rng is not None:
        rb._rng.set_state(state["rng"])
    n = state["len"]
    if not n:
        return
    data = TensorDict(state["data"], batch_size=[n])
    rb.extend(data)  # initialises the storage and writes rows 0..n-1 in order
    rb._writer._cursor = state["cursor"]
    rb._writer._write_count = state["write_count"]
    if "sum_tree" in state:
        s = rb.sampler
        idx = torch.arange(n)
        s._sum_tree[idx] = state["sum_tree"]
        s._min_tree[idx] = state["min_tree"]
        mp = state["max_priority"]
        s._max_priority = tuple(mp) if isinstance(mp, list) else mp
        s._beta = state["beta"]


def save_checkpoint(path: str | Path, payload: dict) -> None:
    atomic_save(payload, path)


def load_checkpoint(path: str | Path) -> dict:
    path = Path(path)
    if path.is_dir():
        path = path / "checkpoint.pt"
    if not path.exists():
        raise FileNotFoundError(f"no checkpoint at {path}")
    return torch.load(path, weights_only=True, map_location="cpu")
