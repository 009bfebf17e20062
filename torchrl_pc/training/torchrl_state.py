"""The one place that knows how TorchRL lays out the state this project checkpoints.

Two pieces of TorchRL state have no ``weights_only``-safe public form in torchrl 0.15:

- the prioritized sampler's segment trees: ``ReplayBuffer.state_dict()`` is public, but
  the sampler's part holds the C++ ``SumSegmentTreeFp32`` / ``MinSegmentTreeFp32``
  objects, which ``torch.load(..., weights_only=True)`` refuses. :func:`replay_state_dict`
  turns them into tensors and :func:`load_replay_state_dict` writes them back into the
  trees of a fresh buffer's own state dict before handing it to ``load_state_dict``;
- the ``Collector``'s carried tensordict (the last observation, the OU noise state and
  ``is_init`` of every plant): ``Collector.state_dict()`` leaves it out ("runtime
  environment state is not generally serializable"), so exact resume reads and sets it
  through :func:`collector_carrier` / :func:`set_collector_carrier`.

Each helper checks the layout it relies on and raises :class:`TorchRLLayoutError`,
naming what changed, instead of saving or restoring the wrong thing;
``tests/test_torchrl_state.py`` fails loudly when a TorchRL release moves them.
"""

from __future__ import annotations

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl_pc.validation import ValidationError

__all__ = [
    "TorchRLLayoutError",
    "replay_state_dict",
    "load_replay_state_dict",
    "collector_carrier",
    "set_collector_carrier",
]

#: The prioritized sampler's state-dict schema this module was written against.
_PER_SCHEMA_VERSION = 1
_TREES = ("_sum_tree", "_min_tree")


class TorchRLLayoutError(RuntimeError):
    """TorchRL's internal state no longer has the layout this project checkpoints."""


def _sampler_state(state: dict) -> dict | None:
    sampler = state.get("_sampler")
    if not isinstance(sampler, dict) or not any(t in sampler for t in _TREES):
        return None  # a uniform sampler: nothing but plain values
    version = sampler.get("_schema_version")
    if version != _PER_SCHEMA_VERSION or not all(t in sampler for t in _TREES):
        raise TorchRLLayoutError(
            f"the prioritized sampler's state_dict changed (schema {version!r}, keys "
            f"{sorted(sampler)}); torchrl_pc/training/torchrl_state.py knows schema "
            f"{_PER_SCHEMA_VERSION} with {_TREES}"
        )
    return sampler


def replay_state_dict(rb) -> dict:
    """``rb.state_dict()`` with the priority trees as tensors (loads with ``weights_only``)."""
    state = rb.state_dict()
    sampler = _sampler_state(state)
    if sampler is not None:
        capacity = rb.storage.max_size
        idx = torch.arange(capacity)
        for t in _TREES:
            sampler[t] = torch.as_tensor(sampler[t][idx]).clone()
    return state


def load_replay_state_dict(rb, state: dict) -> None:
    """Inverse of :func:`replay_state_dict`, into a buffer built with the same settings."""
    sampler = _sampler_state(state)
    if sampler is not None:
        fresh = _sampler_state(rb.state_dict())  # empty trees of the right kind and size
        if fresh is None:
            raise ValidationError(
                "the checkpoint holds a prioritized buffer, this run a uniform one"
            )
        sampler = dict(sampler)
        for t in _TREES:
            values = sampler[t]
            tree = fresh[t]
            tree[torch.arange(values.numel())] = values
            sampler[t] = tree
        state = {**state, "_sampler": sampler}
    rb.load_state_dict(state)


def collector_carrier(collector) -> TensorDictBase:
    """The tensordict the collector carries from one step to the next (a copy)."""
    carrier = getattr(collector, "_carrier", None)
    if not isinstance(carrier, TensorDictBase):
        raise TorchRLLayoutError(
            "torchrl's Collector no longer carries its state in `_carrier` (found "
            f"{type(carrier).__name__}); exact resume cannot restore the collection"
        )
    return carrier.clone()


def set_collector_carrier(collector, state: dict | TensorDictBase) -> None:
    """Restore what :func:`collector_carrier` returned (as a tensordict or its ``to_dict``)."""
    old = collector_carrier(collector)
    new = state if isinstance(state, TensorDictBase) else TensorDict(state, old.batch_size)
    missing = set(old.keys(True, True)) - set(new.keys(True, True))
    if missing:  # the saved carrier also holds what the policy added (the OU noise state)
        raise TorchRLLayoutError(
            f"the collector carries {sorted(map(str, missing))}, which the checkpoint lacks"
        )
    collector._carrier = new.clone()
