"""The ``env`` section of the config: the batched training env's options and their defaults.

Beside the env's code: :class:`~torchrl_pc.envs.ProcessControlEnv` takes its defaults from
:class:`EnvConfig` (one place for each), so an env built directly, as the benchmarks do,
is the env the recipe trains. Imports neither torchrl nor tensordict: the config reference
(``torchrl-pc keys``) reads it without loading them.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any

from torchrl_pc.envs.rewards import REWARDS
from torchrl_pc.validation import ValidationError, check_choice, check_int, check_range

__all__ = ["EnvConfig", "ENV_DEFAULTS"]


@dataclass
class EnvConfig:
    """The ``env`` section: the batched training env (reward, episodes, observation, noise)."""

    num_envs: int = 64
    """Plants stepped in parallel (one tensor op)."""
    reward: str = "paper"
    """``paper`` (eq 1), ``l1`` or ``polar``."""
    reward_c: float = 5.0
    """In-band reward c of eq (1) (the paper leaves it open)."""
    reward_precision: float = 0.0
    """In-band slope of eq (1) (0: eq 1 exactly, flat in the band)."""
    epsilon: float = 0.01
    """Band half-width of eq (1) (the journal's); flat inside, so it sets the offset left."""
    reward_units: str = "box"
    """Units of eq (1)'s error, so of ``epsilon`` and of its ``-sum_i |e_i|``: ``output``,
    each output's own (the paper's, whose 0.01 and c = 5 are set on a 0-10 box); ``box``,
    each error times 10 / its output box's width, the same share of the range on any plant
    (on a 10-wide box exactly ``output``)."""
    reward_on: str = "measured"
    """Reward on the ``measured`` output or the ``noise_free`` one."""
    move_penalty: float = 0.0
    """Move suppression, an MPC's input-rate weight in reward form: minus this x
    ``sum_j |u_j[t] - u_j[t-1]| / (u_high_j - u_low_j)``, ``u`` the input the plant
    receives (at a reset, the rest input); 0: the reward alone."""
    max_steps: int = 200
    """Episode truncation (paper)."""
    settle_steps: int = 5
    """Terminate after this many consecutive in-band steps (paper; 0: never)."""
    setpoints: Any = None
    """Setpoint sampler spec (``torchrl_pc.envs.setpoints.make_sampler``; default: the
    integers in the y box a bounded input holds; MIMO: reachable targets)."""
    include_setpoint: bool = True
    """Observe ``y_set`` (paper: ``<y, y_set>``)."""
    include_error: bool = False
    """Also observe ``y - y_set``."""
    observation: str = "auto"
    """``auto``: at least twice the past outputs and inputs the plant's order needs for a
    state, plus its dead time (``torchrl_pc.envs.state_history``; the paper machine keeps
    ``[y, y_set]``); ``manual``: exactly ``history_y`` / ``history_u``."""
    history_y: int = 0
    """Past outputs in the observation (``auto`` may raise it)."""
    history_u: int = 0
    """Past commanded inputs in the observation (``auto`` may raise it)."""
    output_noise_var: float = 0.0
    """Variance of the measurement noise on the observed output."""
    input_noise_var: float = 0.0
    """Variance of the process noise added to the applied input."""
    trip: Any = "auto"
    """Interlock (``torchrl_pc.envs.interlock``): an output this many output ranges outside
    its box ends the episode with the reward of staying there to its end (``auto``: 1.0 on
    an open-loop unstable plant and on a nonlinear one, which can ignite away from its
    operating point; off on any other; null: off)."""

    def __post_init__(self):
        check_int("env.num_envs", self.num_envs, low=1)
        if self.trip not in ("auto", None):
            if isinstance(self.trip, str):
                raise ValidationError(f"env.trip={self.trip!r}: must be null, auto or a number > 0")
            check_range("env.trip", self.trip, low=0.0, low_open=True)
        check_choice("env.reward", self.reward, REWARDS)
        check_range("env.reward_c", self.reward_c)
        check_range("env.reward_precision", self.reward_precision, low=0.0, high=1.0)
        if self.reward_precision and self.reward != "paper":
            raise ValidationError(
                f"env.reward_precision={self.reward_precision}: applies to env.reward=paper "
                f"only, got env.reward={self.reward!r}"
            )
        check_range("env.epsilon", self.epsilon, low=0.0)
        check_choice("env.reward_units", self.reward_units, ("box", "output"))
        check_choice("env.reward_on", self.reward_on, ("measured", "noise_free"))
        check_range("env.move_penalty", self.move_penalty, low=0.0)
        check_int("env.max_steps", self.max_steps, low=1)
        check_int("env.settle_steps", self.settle_steps)
        check_choice("env.observation", self.observation, ("auto", "manual"))
        check_int("env.history_y", self.history_y)
        check_int("env.history_u", self.history_u)
        check_range("env.output_noise_var", self.output_noise_var, low=0.0)
        check_range("env.input_noise_var", self.input_noise_var, low=0.0)

    def env_kwargs(self) -> dict:
        """Keyword arguments of :class:`~torchrl_pc.envs.ProcessControlEnv` (no ``num_envs``)."""
        skip = ("num_envs", "observation")
        return {f.name: getattr(self, f.name) for f in fields(self) if f.name not in skip}


#: The defaults of :class:`EnvConfig`, read by :class:`~torchrl_pc.envs.ProcessControlEnv`'s
#: signature.
ENV_DEFAULTS = EnvConfig()
