"""Agent parts: networks, the inverted-gradient hook, and the DDPG assembly."""

from torchrl_pc.agents.ddpg import (
    Agent,
    AgentConfig,
    NoiseSchedule,
    make_agent,
    make_loss,
    make_target_updater,
)
from torchrl_pc.agents.inverting_gradients import InvertGradients, invert_gradients
from torchrl_pc.agents.networks import ACTION_MODES, ActorNet, CriticNet, ExportedPolicy

__all__ = [
    "Agent",
    "AgentConfig",
    "NoiseSchedule",
    "make_agent",
    "make_loss",
    "make_target_updater",
    "InvertGradients",
    "invert_gradients",
    "ACTION_MODES",
    "ActorNet",
    "CriticNet",
    "ExportedPolicy",
]
