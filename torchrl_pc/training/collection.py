"""The acting half of Algorithm 1: :class:`Collection` owns the batched env of N plants, the
behaviour policy (the actor with exploration, inside the trim with ``collector.trim``),
its exploration schedule and TorchRL's ``Collector``.
"""

from __future__ import annotations

import math

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModule, TensorDictSequential
from torchrl.envs import TransformedEnv
from torchrl.envs.utils import ExplorationType, set_exploration_type
from torchrl.modules import RandomPolicy

from torchrl_pc.agents.ddpg import Agent, NoiseSchedule
from torchrl_pc.agents.integral_trim import TrimmedActor
from torchrl_pc.envs.process_control import ProcessControlEnv
from torchrl_pc.training.builders import make_collector, make_environment
from torchrl_pc.training.config import TrainConfig
from torchrl_pc.training.torchrl_state import collector_carrier, set_collector_carrier
from torchrl_pc.validation import check_memory_fits

__all__ = ["Collection", "PREFILL_SEED_OFFSET"]

#: The random prefill's env is seeded ``seed + PREFILL_SEED_OFFSET`` (its own plants).
PREFILL_SEED_OFFSET = 10_000


class Collection:
    """The env, the behaviour policy and the collector of one run.

    Parameters
    ----------
    env : ProcessControlEnv
        The training env (:func:`~torchrl_pc.training.builders.make_environment`).
    agent : Agent
        Its actor and exploration module.
    cfg : TrainConfig
        The run's config (``collector``, ``agent``, ``env`` and ``plant`` sections).
    trim_kwargs : dict, optional
        The trim to collect inside (with ``collector.trim``).

    Its checkpoint entries are :attr:`STATE_KEYS`: the env's state and generator, the
    collector's carried tensordict, the collecting trim's state and the exploration cap.
    The collector itself is made by :meth:`start` (it resets the env and draws on
    creation), after the replay memory is filled.
    """

    STATE_KEYS = ("env", "carrier", "trim_state", "exploration")

    def __init__(self, env: ProcessControlEnv, agent: Agent, cfg: TrainConfig, *, trim_kwargs):
        self.env, self.agent, self.cfg = env, agent, cfg
        self.noise_schedule = NoiseSchedule(agent.noise, cfg.agent)
        self.sigma: float | None = None  # the exploration scale of the last batch
        self.trimmed_actor = None
        self.policy = agent.policy
        check_memory_fits(
            agent.memory,
            loss_implementation=cfg.loss.implementation,
            collector_trim=cfg.collector.trim,
        )
        if cfg.collector.trim:
            self.trimmed_actor = TrimmedActor(
                agent.actor_net, env.observation_layout, **trim_kwargs
            )
            module = TensorDictModule(
                self.trimmed_actor, in_keys=["observation", "is_init"], out_keys=["action"]
            )
            self.policy = TensorDictSequential(module, agent.noise)
        self.collector = None
        self._batches = None

    def prefill(self, plant, family) -> TensorDictBase | None:
        """Algorithm 1, line 2: ``collector.init_random_frames`` transitions of a random
        policy on plants of their own (None when it is 0)."""
        n = self.cfg.collector.init_random_frames
        if n <= 0:
            return None
        env = make_environment(
            plant,
            self.cfg.env,
            seed=self.cfg.seed + PREFILL_SEED_OFFSET,
            family=family,
            discount=self.cfg.loss.gamma,
        )
        with torch.no_grad():
            return self._carrying_state(env).rollout(
                math.ceil(n / env.n_envs),
                RandomPolicy(env.action_spec),
                break_when_any_done=False,
            )

    def start(self) -> None:
        """Make the collector (the actor in eval mode: it acts on the plants)."""
        self.agent.actor_net.eval()
        self.collector = make_collector(
            self._carrying_state(self.env),
            self.policy,
            frames_per_batch=self.cfg.collector.frames_per_batch,
        )

    def _carrying_state(self, env: ProcessControlEnv):
        """``env``, with the recurrent actor's ``TensorDictPrimer`` where the agent has
        memory (the state then rides in the tensordict, zeroed at each reset)."""
        if not self.agent.recurrent:
            return env
        return TransformedEnv(env, self.agent.actor_net.primer())

    def collect(self, frames: int) -> TensorDictBase:
        """One batch from the plants, exploring at the scale annealed to ``frames``."""
        self.sigma = self.noise_schedule.update(frames)
        with set_exploration_type(ExplorationType.RANDOM):
            if self._batches is None:
                self._batches = iter(self.collector)
            return next(self._batches)

    def close(self) -> None:
        if self.collector is not None:
            self.collector.shutdown()

    def state_dict(self) -> dict:
        return {
            "env": self.env.state_tensors(),
            "carrier": collector_carrier(self.collector).to_dict(),
            "trim_state": None if self.trimmed_actor is None else self.trimmed_actor.state,
            "exploration": {"sigma_cap": self.noise_schedule.cap},
        }

    def load_state_dict(self, state: dict) -> None:
        self.env.load_state_tensors(state["env"])
        set_collector_carrier(self.collector, state["carrier"])
        if self.trimmed_actor is not None:
            self.trimmed_actor.state = state["trim_state"]
        self.noise_schedule.limit(state["exploration"]["sigma_cap"])
