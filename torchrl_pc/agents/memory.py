"""A policy with memory (``agent.memory=gru``): the actor carries a recurrent state.

The anchor's idea (McClement et al., J. Process Control 2022, the seed paper's group): a
recurrent policy trained over a family of plants adapts to the member it meets, because
its state accumulates what the member's response has shown so far, beyond any fixed
window of past outputs. Here the actor is TorchRL's ``GRUModule`` on the normalised
observation, then a head on the GRU's output beside the observation:

``h' = GRU(obs_n, h)`` (``h`` zeroed where ``is_init``), ``a = head([h', obs_n])``

in the same units, bounds and action modes as :class:`~torchrl_pc.agents.networks.ActorNet`.
The critic stays the observation-window MLP. ``GRUModule`` holds the cell and makes the
env's primer; the step is written on its ``nn.GRU`` in tensors (its tensordict forward
fixes the batch size under ``torch.export``), equal to ``GRUModule``'s own forward (a test).

**Training (stored state).** The collector carries the state in the tensordict
(``"recurrent_state"``, and its successor under ``"next"``; the env gets the GRU's
``TensorDictPrimer``), so each replayed transition holds the state the actor had when it
acted. The loss runs the actor one step from that stored state and the target actor one
step from the stored successor: R2D2's stored-state strategy without burn-in
(Kapturowski et al., ICLR 2019). Gradients reach the GRU through one step only
(truncated backpropagation of length 1); the stored state is that of an older actor. Both
are the known costs of the strategy, and the reason it is an option, not the default.

**Acting.** :meth:`RecurrentActorNet.controller` is the deterministic policy as a stateful
callable (``reset(n)``, then ``obs -> action``), which is how every evaluation, the trim
and the report call a controller; the export holds the state as an explicit input and
output (``recurrent_state``).
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import nn
from torchrl.modules import GRUModule

from torchrl_pc.agents.networks import BoundedActor, _Affine, _check_action, _final, _mlp
from torchrl_pc.run_record import StatefulPolicy

__all__ = ["RecurrentActorNet", "STATE_KEY", "ExportedRecurrentPolicy"]

#: The tensordict entry of the actor's recurrent state (``"next"`` holds its successor).
STATE_KEY = "recurrent_state"


class RecurrentActorNet(BoundedActor):
    """Deterministic recurrent policy ``(obs, h, is_init) -> (action, h')``.

    Parameters
    ----------
    obs_loc, obs_scale : tensor ``[obs_dim]``
        Observation normalisation (``ProcessControlEnv.observation_loc`` / ``_scale``).
    u_low, u_high : tensor ``[n_u]``
        Action bounds.

    Keyword Arguments
    -----------------
    memory_size : int
        Width of the GRU's state.
    hidden, action_mode, invert_margin, init_scale, max_move, u_prev_index
        As :class:`~torchrl_pc.agents.networks.ActorNet` (``hidden``: the head's layers).

    ``h`` is ``[B, 1, memory_size]`` (TorchRL's layout: one layer) and ``is_init [B, 1]``
    (bool) marks rows whose episode starts now (their state is zeroed first).

    Examples
    --------
    >>> net = RecurrentActorNet(torch.zeros(2), torch.ones(2), torch.zeros(1),
    ...                         torch.ones(1), memory_size=4, hidden=[8])
    >>> policy = net.controller()
    >>> policy.reset(3)
    >>> policy(torch.rand(3, 2)).shape, policy.state.shape
    (torch.Size([3, 1]), torch.Size([3, 1, 4]))
    """

    def __init__(
        self,
        obs_loc,
        obs_scale,
        u_low,
        u_high,
        *,
        memory_size: int = 32,
        hidden: Sequence[int] = (64,),
        action_mode: str = "invert",
        invert_margin: float = 0.0,
        init_scale: float = 3e-3,
        max_move: float | None = None,
        u_prev_index: int | None = None,
    ):
        super().__init__()
        obs_dim = int(torch.as_tensor(obs_loc).numel())
        n_u = _check_action(u_low, obs_dim, action_mode, max_move, u_prev_index)
        self.memory_size = int(memory_size)
        self.normalize = _Affine(obs_loc, obs_scale)
        self.gru = GRUModule(
            input_size=obs_dim,
            hidden_size=self.memory_size,
            in_keys=["obs_n", STATE_KEY, "is_init"],
            out_keys=["memory", ("next", STATE_KEY)],
        )
        hidden = list(hidden)
        width = self.memory_size + obs_dim
        self.body = nn.Sequential(*_mlp([width, *hidden], False))
        self.head = _final(hidden[-1] if hidden else width, n_u, init_scale)
        self._init_action(u_low, u_high, action_mode, invert_margin, max_move, u_prev_index)

    def initial_state(self, n: int) -> torch.Tensor:
        """The state of ``n`` loops at an episode's start (zeros), ``[n, 1, memory_size]``."""
        return torch.zeros(n, 1, self.memory_size, device=self.u_low.device)

    def action(self, obs, state, is_init):
        """``(action, next_state)`` before the training-only gradient hook."""
        x = self.normalize(obs)
        # GRUModule's single-step forward, in tensors (its tensordict path fixes the batch
        # size under torch.export): zero the state where an episode starts, one GRU step.
        state = torch.where(is_init.reshape(-1, 1, 1), torch.zeros_like(state), state)
        memory, nxt = self.gru.gru(x.unsqueeze(1), state.transpose(0, 1).contiguous())
        memory, nxt = memory.squeeze(1), nxt.transpose(0, 1)
        return self._to_action(self.head(self.body(torch.cat([memory, x], -1))), obs), nxt

    def forward(self, obs, state, is_init):
        p, nxt = self.action(obs, state, is_init)
        return self._hook(p), nxt

    def controller(self) -> "StatefulPolicy":
        """This actor as the deterministic policy evaluations call: a stateful
        ``obs -> action`` with ``reset(n)`` (a new one at each call)."""
        return StatefulPolicy(self.action, memory_size=self.memory_size)

    def primer(self):
        """TorchRL's ``TensorDictPrimer`` for an env a collector steps with this actor."""
        return self.gru.make_tensordict_primer()


class ExportedRecurrentPolicy(nn.Module):
    """The recurrent policy for deployment: ``(obs, state, is_init) -> (action, state')``,
    the action clipped to the bounds. Exported by :func:`torchrl_pc.training.export_policy`
    (inputs ``observation``, ``recurrent_state``, ``is_init``; outputs ``action``,
    ``recurrent_state_next``)."""

    def __init__(self, actor: RecurrentActorNet):
        super().__init__()
        self.actor = actor

    def forward(self, obs, state, is_init):
        action, nxt = self.actor.action(obs, state, is_init)
        return torch.clamp(action, self.actor.u_low, self.actor.u_high), nxt
