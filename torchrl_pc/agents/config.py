"""The ``agent`` section of the config (networks, exploration) and the loss's choices.

Beside the agent's code, and importing neither torchrl nor tensordict: the config
reference (``torchrl-pc keys``) and the recipe's validation read it without loading the
agent's libraries.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from torchrl_pc.agents.networks import ACTION_MODES
from torchrl_pc.validation import (
    ValidationError,
    check_choice,
    check_hidden,
    check_int,
    check_range,
)

__all__ = ["AgentConfig", "LOSS_IMPLEMENTATIONS", "MEMORY_KINDS"]

#: ``loss.implementation``: the project's :class:`~torchrl_pc.agents.direct_loss.DirectDDPGLoss`
#: or torchrl's ``DDPGLoss``.
LOSS_IMPLEMENTATIONS = ("direct", "torchrl")

#: ``agent.memory``: none (the observation-window MLP) or a GRU
#: (:mod:`torchrl_pc.agents.memory`).
MEMORY_KINDS = ("none", "gru")


@dataclass
class AgentConfig:
    """The ``agent`` section: networks and exploration (defaults: the ``fast`` recipe).

    Every field is validated at construction; errors name the key as ``agent.<field>``.
    """

    actor_hidden: list[int] = field(default_factory=lambda: [64, 64])
    """Actor hidden widths; smaller than the paper's 400-300, which update slower on a CPU
    (docs/benchmarks/update_cost.md)."""
    critic_hidden: list[int] = field(default_factory=lambda: [64, 64])
    """Critic hidden widths."""
    actor_batch_norm: bool = False
    """Batch-normalise the actor (the paper does; it prevents learning here:
    docs/benchmarks/ablations.md)."""
    critic_batch_norm: bool = False
    """Batch-normalise the critic's layers before the action joins (DDPG); needs
    ``critic_action_layer >= 1``."""
    critic_action_layer: int = 0
    """Hidden layer the action joins the critic at: 0 (input) or DDPG's 1; 0 learns faster
    here (docs/benchmarks/ablations.md)."""
    action_mode: str = "invert"
    """How the actor meets the bounds: ``invert`` (eq 5), ``tanh``, ``clip`` or ``none``."""
    invert_margin: float = 0.1
    """Widen eq (5)'s bounds by this fraction of the range each side (0: eq 5 exactly)."""
    init_scale: float = 3e-3
    """Final layers drawn from U[-init_scale, init_scale]."""
    max_move: float | None = None
    """Velocity-form actor: ``u = u_(t-1) + move``, move bounded by this fraction of the range."""
    memory: str = "none"
    """``gru``: a policy with memory, the actor a GRU whose state the collector carries and
    the replay stores (``torchrl_pc.agents.memory``); ``none``: the observation-window
    MLP. With ``gru``, ``agent.actor_hidden`` sizes the head after the GRU."""
    memory_size: int = 32
    """Width of the GRU's state (with ``agent.memory=gru``)."""
    exploration: str = "ou"
    """Exploration noise: ``ou`` (Ornstein-Uhlenbeck, the paper) or ``gaussian``."""
    ou_theta: float = 0.15
    """Mean reversion of the OU process per sample."""
    sigma_init: float = 0.1
    """Exploration scale at the start, as a fraction of the action range, annealed ..."""
    sigma_end: float = 0.02
    """... linearly down to this ..."""
    sigma_anneal_frames: int = 50_000
    """... over this many frames."""

    def __post_init__(self):
        check_hidden("agent.actor_hidden", self.actor_hidden)
        check_hidden("agent.critic_hidden", self.critic_hidden)
        check_int("agent.critic_action_layer", self.critic_action_layer)
        if self.critic_action_layer > len(self.critic_hidden) - 1:
            raise ValidationError(
                f"agent.critic_action_layer={self.critic_action_layer}: must be in "
                f"[0, {len(self.critic_hidden) - 1}] (one less than agent.critic_hidden's length)"
            )
        if self.critic_batch_norm and self.critic_action_layer == 0:
            raise ValidationError(
                "agent.critic_batch_norm=true: batch norm acts on the critic's layers before "
                "the action joins (DDPG), and with agent.critic_action_layer=0 there are none; "
                "set agent.critic_action_layer=1 (DDPG's layout) or leave it off"
            )
        check_choice("agent.action_mode", self.action_mode, ACTION_MODES)
        check_range("agent.invert_margin", self.invert_margin, low=0.0)
        check_range("agent.init_scale", self.init_scale, low=0.0, low_open=True)
        if self.max_move is not None:
            check_range("agent.max_move", self.max_move, low=0.0, high=1.0, low_open=True)
        check_choice("agent.memory", self.memory, MEMORY_KINDS)
        check_int("agent.memory_size", self.memory_size, low=1)
        if self.memory != "none" and self.actor_batch_norm:
            raise ValidationError(
                f"agent.actor_batch_norm=true with agent.memory={self.memory}: the recurrent "
                "actor has no batch norm; leave agent.actor_batch_norm off"
            )
        check_choice("agent.exploration", self.exploration, ("ou", "gaussian"))
        check_range("agent.ou_theta", self.ou_theta, low=0.0, low_open=True)
        check_range("agent.sigma_init", self.sigma_init, low=0.0)
        check_range("agent.sigma_end", self.sigma_end, low=0.0, high=self.sigma_init)
        check_int("agent.sigma_anneal_frames", self.sigma_anneal_frames, low=1)
