"""The deployed controller as one step with its state in and out, for export.

A plant PC runs what the report evaluated: the actor, the observation's histories as
the env keeps them, and the trim (:class:`~torchrl_pc.agents.IntegralTrim`) where the
run has one. :class:`DeployedController` is that step as a ``torch.nn.Module`` whose
state is explicit, so ``torch.export`` and ONNX hold all of it:

``forward(y, y_set, [y_hist], [u_hist], [recurrent_state], [z, prev, age], [start]) ->
(u, [y_hist], [u_hist], [recurrent_state], [z, prev, age])``

``y``/``y_set [B, n_y]`` the measured output and the setpoint; ``y_hist [B, d_y, n_y]``
and ``u_hist [B, d_u, n_u]`` the past outputs and commanded inputs (present when the
observation has them); ``recurrent_state [B, 1, memory_size]`` a recurrent actor's state
(``agent.memory``); ``z``, ``prev [B, n_y]`` and ``age [B, 1]`` the trim's state and
``start [B, 1]`` (bool) a new episode (present with a trim or a memory). ``u`` is the
input, clipped to the bounds as the env clips it, and the histories come back shifted by
one sample. The numpy side is :class:`torchrl_pc.deploy.Controller`.
"""

from __future__ import annotations

import torch
from torch import nn

from torchrl_pc.agents.integral_trim import IntegralTrim
from torchrl_pc.agents.memory import ExportedRecurrentPolicy
from torchrl_pc.envs.observation import observation_vector

__all__ = ["DeployedController", "state_names"]


def state_names(history_y: int, history_u: int, trim: bool, memory: bool = False) -> list[str]:
    """The state inputs of :class:`DeployedController`, in order (the outputs drop ``start``)."""
    names = (["y_hist"] if history_y else []) + (["u_hist"] if history_u else [])
    names += (["recurrent_state"] if memory else []) + (["z", "prev", "age"] if trim else [])
    return names + (["start"] if trim or memory else [])


class DeployedController(nn.Module):
    """The controller of a run as a step function (see the module docstring).

    Parameters
    ----------
    policy : nn.Module
        The exported actor (:class:`~torchrl_pc.agents.networks.ExportedPolicy`, or
        :class:`~torchrl_pc.agents.memory.ExportedRecurrentPolicy`).
    layout : dict of str to slice
        The observation layout.
    u_low, u_high : tensor ``[n_u]``
        The input bounds.
    trim_kwargs : dict, optional
        :class:`~torchrl_pc.agents.IntegralTrim`'s keyword arguments
        (:func:`~torchrl_pc.agents.integral_trim.trim_settings`), or None.
    """

    def __init__(self, policy: nn.Module, layout: dict, *, u_low, u_high, trim_kwargs=None):
        super().__init__()
        self.policy = policy
        self.layout = dict(layout)
        self.n_y = layout["y"].stop - layout["y"].start
        self.n_u = int(torch.as_tensor(u_low).numel())
        self.d_y = 0 if "y_history" not in layout else _width(layout["y_history"]) // self.n_y
        self.d_u = 0 if "u_history" not in layout else _width(layout["u_history"]) // self.n_u
        self.register_buffer("u_low", torch.as_tensor(u_low, dtype=torch.float32).clone())
        self.register_buffer("u_high", torch.as_tensor(u_high, dtype=torch.float32).clone())
        self.trim = None if trim_kwargs is None else IntegralTrim(policy, layout, **trim_kwargs)
        self.memory = isinstance(policy, ExportedRecurrentPolicy)
        self.names = state_names(self.d_y, self.d_u, self.trim is not None, self.memory)

    def forward(self, y: torch.Tensor, y_set: torch.Tensor, *state: torch.Tensor):
        s = dict(zip(self.names, state, strict=True))
        obs = observation_vector(self.layout, y, y_set, s.get("y_hist"), s.get("u_hist"))
        out, policy, memory = [], self.policy, []
        if self.memory:  # one step of the recurrent actor from its state, kept for the output

            def policy(o):
                action, nxt = self.policy(o, s["recurrent_state"], s["start"])
                memory.append(nxt)
                return action

        if self.trim is None:
            action = policy(obs)
        else:
            action, z, prev, age = self.trim.step(
                policy, obs, s["z"], s["prev"], s["age"], s["start"]
            )
        u = torch.clamp(action, self.u_low, self.u_high)
        if self.d_y:
            out.append(torch.cat([y.unsqueeze(1), s["y_hist"][:, :-1]], 1))
        if self.d_u:
            out.append(torch.cat([u.unsqueeze(1), s["u_hist"][:, :-1]], 1))
        out += memory
        if self.trim is not None:
            out += [z, prev, age]
        return (u, *out)


def _width(s: slice) -> int:
    return s.stop - s.start
