"""Agent parts: networks, the inverted-gradient hook, the DDPG assembly, and the
integrating setpoint trim for offset-free deployment."""

from torchrl_pc.agents.ddpg import (
    Agent,
    AgentConfig,
    NoiseSchedule,
    ddpg_update,
    make_agent,
    make_loss,
    make_target_updater,
)
from torchrl_pc.agents.integral_trim import IntegralTrim, TrimmedActor, auto_trim
from torchrl_pc.agents.inverting_gradients import InvertGradients, invert_gradients
from torchrl_pc.agents.networks import ACTION_MODES, ActorNet, CriticNet, ExportedPolicy

__all__ = [
    "Agent",
    "AgentConfig",
    "NoiseSchedule",
    "ddpg_update",
    "make_agent",
    "make_loss",
    "make_target_updater",
    "IntegralTrim",
    "TrimmedActor",
    "auto_trim",
    "InvertGradients",
    "invert_gradients",
    "ACTION_MODES",
    "ActorNet",
    "CriticNet",
    "ExportedPolicy",
]
