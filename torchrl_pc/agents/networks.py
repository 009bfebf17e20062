"""Actor ``pi(s)`` and critic ``Q(s, a)`` networks in engineering units.

Both networks normalise their inputs from the env's bounds (observation entries
and actions mapped to about [-1, 1]), so no user scales anything by hand; the
actor returns actions in engineering units.

Architecture (DDPG, Lillicrap et al. 2016, as the paper uses): hidden layers
with ReLU, optional batch normalisation on the hidden layers, final layers
initialised uniformly in ``[-3e-3, 3e-3]``; in the critic the action joins at
the second hidden layer (``action_layer=1``; 0 joins it at the input).

Batch normalisation: networks are in train mode inside the loss (batch
statistics of the sampled minibatch) and must be in eval mode (running
statistics) whenever they act on the plant, including during collection and on a
batch of one; the training loop switches the actor to eval before each
collection and back to train before each update.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import nn

from torchrl_pc.agents.inverting_gradients import InvertGradients
from torchrl_pc.validation import ValidationError

__all__ = ["ActorNet", "BoundedActor", "CriticNet", "ACTION_MODES", "ExportedPolicy"]

#: How the actor keeps actions inside the bounds.
ACTION_MODES = ("invert", "tanh", "clip", "none")


def _mlp(sizes: Sequence[int], batch_norm: bool) -> list[nn.Module]:
    layers: list[nn.Module] = []
    for i in range(len(sizes) - 1):
        layers.append(nn.Linear(sizes[i], sizes[i + 1]))
        if batch_norm:
            layers.append(nn.BatchNorm1d(sizes[i + 1]))
        layers.append(nn.ReLU())
    return layers


def _final(n_in: int, n_out: int, init_scale: float) -> nn.Linear:
    lin = nn.Linear(n_in, n_out)
    nn.init.uniform_(lin.weight, -init_scale, init_scale)
    nn.init.uniform_(lin.bias, -init_scale, init_scale)
    return lin


class _Affine(nn.Module):
    """``(x - loc) / scale`` with buffers (moves with the module, saved in state dicts)."""

    def __init__(self, loc: torch.Tensor, scale: torch.Tensor):
        super().__init__()
        self.register_buffer("loc", torch.as_tensor(loc, dtype=torch.float32).clone())
        self.register_buffer("scale", torch.as_tensor(scale, dtype=torch.float32).clone())

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return (x - self.loc) / self.scale


def _head_to_action(
    z: torch.Tensor,
    obs: torch.Tensor,
    incremental: bool,
    squash: bool,
    u_prev_index: int,
    n_u: int,
    u_center: torch.Tensor,
    u_half: torch.Tensor,
    u_move: torch.Tensor,
) -> torch.Tensor:
    """The actor head's output ``z`` as an action: ``u_{t-1} + u_move tanh(z)`` (velocity
    form), else ``u_center + u_half z`` (``z`` squashed first with ``squash``). One
    function for the training actor and the exported policy."""
    if incremental:
        u_prev = obs[:, u_prev_index : u_prev_index + n_u]
        return u_prev + u_move * torch.tanh(z)
    if squash:
        z = torch.tanh(z)
    return u_center + u_half * z


def _check_action(u_low, obs_dim: int, action_mode: str, max_move, u_prev_index) -> int:
    """The actor's action options checked (the number of inputs returned)."""
    if action_mode not in ACTION_MODES:
        raise ValidationError(f"unknown action_mode {action_mode!r}; choose one of {ACTION_MODES}")
    n_u = int(torch.as_tensor(u_low).numel())
    if max_move is not None:
        if not 0.0 < max_move <= 1.0:  # also False for NaN
            raise ValidationError(f"max_move must be in (0, 1] of the input range, got {max_move}")
        if u_prev_index is None or not 0 <= u_prev_index <= obs_dim - n_u:
            raise ValidationError(
                f"max_move needs u_prev_index, the start of u_(t-1) in the observation "
                f"(0 .. {obs_dim - n_u}), got {u_prev_index}"
            )
    return n_u


class BoundedActor(nn.Module):
    """What every actor shares: its bounds, its action mode and the mapping of the head's
    output to an action in engineering units (:class:`ActorNet`,
    :class:`~torchrl_pc.agents.memory.RecurrentActorNet`)."""

    def _init_action(self, u_low, u_high, action_mode, invert_margin, max_move, u_prev_index):
        u_low = torch.as_tensor(u_low, dtype=torch.float32)
        u_high = torch.as_tensor(u_high, dtype=torch.float32)
        self.incremental = max_move is not None
        self.u_prev_index = int(u_prev_index) if self.incremental else 0
        self.n_u = u_low.numel()
        self.register_buffer("u_low", u_low.clone())
        self.register_buffer("u_high", u_high.clone())
        self.register_buffer("u_center", (u_low + u_high) / 2)
        self.register_buffer("u_half", (u_high - u_low) / 2)
        self.register_buffer("u_move", (u_high - u_low) * (max_move or 0.0))
        self.action_mode = action_mode
        self.invert = (
            InvertGradients(u_low, u_high, margin=invert_margin)
            if action_mode == "invert"
            else None
        )

    def _to_action(self, z: torch.Tensor, obs: torch.Tensor) -> torch.Tensor:
        """The head's output ``z`` as the action (clamped with ``action_mode="clip"``)."""
        p = _head_to_action(
            z,
            obs,
            self.incremental,
            self.action_mode == "tanh",
            self.u_prev_index,
            self.n_u,
            self.u_center,
            self.u_half,
            self.u_move,
        )
        if self.action_mode == "clip":
            p = torch.clamp(p, self.u_low, self.u_high)
        return p

    def _hook(self, p: torch.Tensor) -> torch.Tensor:
        """The training-only inverting-gradients hook (eq 5), where the mode has it."""
        return p if self.invert is None else self.invert(p)


class ActorNet(BoundedActor):
    """Deterministic policy ``obs [B, obs_dim] -> action [B, n_u]`` in engineering units.

    Parameters
    ----------
    obs_loc, obs_scale : tensor ``[obs_dim]``
        Observation normalisation (``ProcessControlEnv.observation_loc`` / ``_scale``).
    u_low, u_high : tensor ``[n_u]``
        Action bounds.

    Keyword Arguments
    -----------------
    hidden : sequence of int
        Hidden layer widths (paper: 400, 300).
    batch_norm : bool
        Batch normalisation after each hidden linear layer.
    action_mode : {"invert", "tanh", "clip", "none"}
        ``invert``: unsquashed output with the inverting-gradients hook (eq 5);
        ``tanh``: squashed into the bounds; ``clip``: clamped to the bounds
        (zero gradient outside); ``none``: unsquashed, no hook.
    invert_margin : float
        Widening of the bounds used by eq (5)'s scaling (fraction of the range).
    init_scale : float
        Final layer initialised in ``[-init_scale, init_scale]``.
    max_move : float, optional
        Velocity form: the network outputs a move and the action is
        ``u_{t-1} + max_move (u_high - u_low) tanh(z)``, with ``u_{t-1}`` read
        from the observation at ``u_prev_index``. Integral action is then built
        in: a zero move holds the input exactly, so a small steady error needs
        only a small move, not an input accurate to ``1e-5`` of its range (what
        an ill-conditioned plant asks of an absolute action). ``None``
        (default): the network outputs the action itself, as in the paper.
    u_prev_index : int, optional
        Start of ``u_{t-1}`` (``n_u`` entries) in the observation; required
        with ``max_move`` (``env.observation_layout["u_history"].start``).

    Examples
    --------
    >>> net = ActorNet(torch.zeros(2), torch.ones(2), torch.zeros(1), torch.full((1,), 100.0),
    ...                hidden=[8, 8])
    >>> net(torch.rand(4, 2)).shape
    torch.Size([4, 1])
    """

    def __init__(
        self,
        obs_loc,
        obs_scale,
        u_low,
        u_high,
        *,
        hidden: Sequence[int] = (400, 300),
        batch_norm: bool = False,
        action_mode: str = "invert",
        invert_margin: float = 0.0,
        init_scale: float = 3e-3,
        max_move: float | None = None,
        u_prev_index: int | None = None,
    ):
        super().__init__()
        obs_dim = int(torch.as_tensor(obs_loc).numel())
        n_u = _check_action(u_low, obs_dim, action_mode, max_move, u_prev_index)
        self.normalize = _Affine(obs_loc, obs_scale)
        hidden = list(hidden)
        self.body = nn.Sequential(*_mlp([obs_dim, *hidden], batch_norm))
        self.head = _final(hidden[-1] if hidden else obs_dim, n_u, init_scale)
        self._init_action(u_low, u_high, action_mode, invert_margin, max_move, u_prev_index)

    def action(self, obs: torch.Tensor) -> torch.Tensor:
        """The action before the training-only gradient hook."""
        return self._to_action(self.head(self.body(self.normalize(obs))), obs)

    def controller(self):
        """The deterministic policy as evaluations call it, ``obs -> action``
        (:meth:`action`; a recurrent actor's is stateful)."""
        return self.action

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self._hook(self.action(obs))


class CriticNet(nn.Module):
    """Action value ``Q(obs [B, obs_dim], action [B, n_u]) -> [B, 1]``.

    Keyword Arguments
    -----------------
    hidden : sequence of int (at least one layer)
    batch_norm : bool
        Batch normalisation on the hidden layers before the action joins.
    action_layer : int
        Index of the hidden layer the (normalised) action joins: 1 as in DDPG
        (after the first hidden layer), 0 at the input.
    """

    def __init__(
        self,
        obs_loc,
        obs_scale,
        u_low,
        u_high,
        *,
        hidden: Sequence[int] = (400, 300),
        batch_norm: bool = False,
        action_layer: int = 1,
        init_scale: float = 3e-3,
    ):
        super().__init__()
        hidden = list(hidden)
        if not hidden:
            raise ValidationError("the critic needs at least one hidden layer")
        if not 0 <= action_layer < len(hidden):
            raise ValidationError(
                f"action_layer must be in [0, {len(hidden) - 1}], got {action_layer}"
            )
        u_low = torch.as_tensor(u_low, dtype=torch.float32)
        u_high = torch.as_tensor(u_high, dtype=torch.float32)
        obs_dim, n_u = int(torch.as_tensor(obs_loc).numel()), u_low.numel()
        self.normalize_obs = _Affine(obs_loc, obs_scale)
        self.normalize_act = _Affine((u_low + u_high) / 2, (u_high - u_low) / 2)
        self.action_layer = action_layer
        pre = [obs_dim, *hidden[:action_layer]]
        self.pre = nn.Sequential(*_mlp(pre, batch_norm)) if action_layer else nn.Identity()
        post = [pre[-1] + n_u, *hidden[action_layer:]]
        self.post = nn.Sequential(*_mlp(post, False))
        self.head = _final(hidden[-1], 1, init_scale)

    def forward(self, obs: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        h = self.pre(self.normalize_obs(obs))
        h = torch.cat([h, self.normalize_act(action)], -1)
        return self.head(self.post(h))


class ExportedPolicy(nn.Module):
    """The deterministic policy for deployment: observation in, clipped action out.

    ``forward(obs [B, obs_dim] float32) -> action [B, n_u]`` in engineering units,
    clipped to the bounds; eval-mode batch normalisation. Exported with ``torch.export``
    and ONNX by :func:`torchrl_pc.training.export_policy`.
    """

    def __init__(self, actor: ActorNet):
        super().__init__()
        self.normalize = actor.normalize
        self.body = actor.body
        self.head = actor.head
        self.register_buffer("u_low", actor.u_low.clone())
        self.register_buffer("u_high", actor.u_high.clone())
        self.register_buffer("u_center", actor.u_center.clone())
        self.register_buffer("u_half", actor.u_half.clone())
        self.register_buffer("u_move", actor.u_move.clone())
        self.squash = actor.action_mode == "tanh"
        self.incremental = actor.incremental
        self.u_prev_index, self.n_u = actor.u_prev_index, actor.n_u

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        z = self.head(self.body(self.normalize(obs)))
        p = _head_to_action(
            z,
            obs,
            self.incremental,
            self.squash,
            self.u_prev_index,
            self.n_u,
            self.u_center,
            self.u_half,
            self.u_move,
        )
        return torch.clamp(p, self.u_low, self.u_high)
