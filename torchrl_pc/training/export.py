"""Export of the deterministic policy as TorchScript."""

from __future__ import annotations

import copy
from pathlib import Path

import torch

from torchrl_pc.agents.networks import ActorNet, ExportedPolicy
from torchrl_pc.training.checkpoint import atomic_save

__all__ = ["export_policy", "load_policy"]


def export_policy(actor: ActorNet, path: str | Path) -> torch.jit.ScriptModule:
    """Script ``actor`` (eval mode, clipped to its bounds) and save it atomically.

    The saved module maps a float32 observation ``[B, obs_dim]`` in the env's
    documented layout to the action ``[B, n_u]`` in engineering units.
    """
    pol = ExportedPolicy(copy.deepcopy(actor)).eval()
    scripted = torch.jit.script(pol)
    atomic_save(scripted, path, saver=torch.jit.save)
    return scripted


def load_policy(path: str | Path) -> torch.jit.ScriptModule:
    """Load a ``policy.pt`` written by :func:`export_policy`."""
    return torch.jit.load(str(path), map_location="cpu").eval()
