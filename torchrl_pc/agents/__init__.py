"""Agent parts: networks, the inverted-gradient hook, the DDPG assembly, and the
integrating setpoint trim for offset-free deployment.

The names below load on first use, so the config (:mod:`torchrl_pc.agents.config`) is
read without importing torchrl.
"""

from torchrl_pc.lazy import lazy_names

#: Public name -> the module that defines it (loaded on first access).
_LAZY = {
    "Agent": "torchrl_pc.agents.ddpg",
    "AgentConfig": "torchrl_pc.agents.config",
    "NoiseSchedule": "torchrl_pc.agents.ddpg",
    "ddpg_update": "torchrl_pc.agents.ddpg",
    "make_agent": "torchrl_pc.agents.ddpg",
    "make_loss": "torchrl_pc.agents.ddpg",
    "make_target_updater": "torchrl_pc.agents.ddpg",
    "IntegralTrim": "torchrl_pc.agents.integral_trim",
    "TrimmedActor": "torchrl_pc.agents.integral_trim",
    "auto_trim": "torchrl_pc.agents.integral_trim",
    "InvertGradients": "torchrl_pc.agents.inverting_gradients",
    "invert_gradients": "torchrl_pc.agents.inverting_gradients",
    "ACTION_MODES": "torchrl_pc.agents.networks",
    "ActorNet": "torchrl_pc.agents.networks",
    "CriticNet": "torchrl_pc.agents.networks",
    "ExportedPolicy": "torchrl_pc.agents.networks",
}

__all__ = list(_LAZY)


__getattr__, __dir__ = lazy_names(__name__, _LAZY)
