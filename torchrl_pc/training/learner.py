"""The update half of Algorithm 1: :class:`Learner` owns the loss, both optimisers, the
target updater and the replay memory, makes ``update(n)`` DDPG updates and checks that
what it learns stays finite.

Divergence is caught where it starts: every update's losses and Q-values, and the
networks after every call, must be finite, else :class:`NonFinite` says what and at
which update of the call (the run turns it into
:class:`~torchrl_pc.training.run.TrainingDiverged`, naming the frames and the last good
checkpoint); a non-finite network is never checkpointed, exported or put on a plant.
"""

from __future__ import annotations

import math

import torch
from tensordict import TensorDictBase

from torchrl_pc.agents.ddpg import Agent, ddpg_update, make_loss, make_target_updater
from torchrl_pc.agents.memory import STATE_KEY
from torchrl_pc.training.builders import make_optimizers, make_replay_buffer
from torchrl_pc.training.config import TrainConfig
from torchrl_pc.training.torchrl_state import load_replay_state_dict, replay_state_dict

__all__ = ["Learner", "NonFinite", "REPLAY_KEYS"]

#: What a transition keeps in the replay memory.
REPLAY_KEYS = (
    "observation",
    "action",
    ("next", "observation"),
    ("next", "reward"),
    ("next", "done"),
    ("next", "terminated"),
)

#: What a transition also keeps with a recurrent actor (``agent.memory``): the state it
#: acted from, its successor and the episode-start flag that zeroes the state.
MEMORY_REPLAY_KEYS = (STATE_KEY, ("next", STATE_KEY), "is_init")

#: Loss entries that must stay finite (TorchRL's DDPGLoss outputs).
_WATCHED = ("loss_value", "loss_actor", "pred_value_max", "target_value_max")


class NonFinite(ArithmeticError):
    """A loss, Q-value or network entry became non-finite: ``what``, and ``index``, the
    update of the call (1-based) whose result it is (0: a network checked between calls)."""

    def __init__(self, what: str, *, index: int = 0):
        super().__init__(what)
        self.what, self.index = what, index


class Learner:
    """Loss, optimisers, target networks and replay of one run (the ``loss``, ``optim`` and
    ``replay`` sections of ``cfg``), for the networks of ``agent``.

    Its checkpoint entries are :attr:`STATE_KEYS`: the networks, the loss (with the
    target networks), both optimisers, the hard updater's counter and the replay memory
    with its priorities.
    """

    STATE_KEYS = ("actor", "critic", "loss", "opt_actor", "opt_critic", "updater_counter", "replay")

    def __init__(self, agent: Agent, cfg: TrainConfig):
        self.agent = agent
        self.loss = make_loss(
            agent,
            gamma=cfg.loss.gamma,
            loss_function=cfg.loss.loss_function,
            implementation=cfg.loss.implementation,
        )
        self.target_updater = make_target_updater(
            self.loss,
            kind=cfg.loss.target_update,
            tau=cfg.loss.tau,
            hard_every=cfg.loss.hard_every,
            implementation=cfg.loss.implementation,
        )
        self.opt_actor, self.opt_critic = make_optimizers(
            self.loss,
            actor_lr=cfg.optim.actor_lr,
            critic_lr=cfg.optim.critic_lr,
            critic_weight_decay=cfg.optim.critic_weight_decay,
        )
        self.replay = make_replay_buffer(cfg.replay, seed=cfg.seed)
        self._replay_cfg = cfg.replay
        self._keys = REPLAY_KEYS + (MEMORY_REPLAY_KEYS if agent.recurrent else ())
        self._grad_clip = cfg.optim.grad_clip

    def anneal(self, frames: int) -> None:
        """The PER exponent at ``frames`` collected: ``replay.beta`` to ``replay.beta_end``
        linearly over ``replay.beta_anneal_frames`` (by frames, not calls, so a change of
        ``collector.frames_per_batch`` keeps the schedule; TorchRL's ``LinearScheduler``
        counts calls)."""
        r = self._replay_cfg
        if r.prioritized:
            frac = min(frames / r.beta_anneal_frames, 1.0)
            self.replay.sampler.beta = r.beta + frac * (r.beta_end - r.beta)

    def extend(self, data: TensorDictBase) -> None:
        """Store a batch of transitions (any batch shape)."""
        self.replay.extend(data.reshape(-1).select(*self._keys))

    def update(self, n: int) -> TensorDictBase | None:
        """``n`` DDPG updates: sample, :func:`~torchrl_pc.agents.ddpg.ddpg_update`,
        priorities, target networks; the networks are in train mode during them and in
        eval mode after. Returns the last update's losses (None when ``n`` is 0).

        Raises :class:`NonFinite` at the first non-finite loss (before a non-finite
        priority or target spreads it) or, after the updates, network entry.
        """
        actor, critic = self.agent.actor_net, self.agent.critic_net
        actor.train(), critic.train()
        out = None
        for done in range(n):
            batch = self.replay.sample()
            out = ddpg_update(
                self.loss,
                batch,
                opt_actor=self.opt_actor,
                opt_critic=self.opt_critic,
                grad_clip=self._grad_clip,
            )
            _check_losses(out, index=done + 1)
            if self._replay_cfg.prioritized:
                self.replay.update_tensordict_priority(batch)
            self.target_updater.step()
        actor.eval(), critic.eval()
        try:
            self.check_networks()  # before the actor acts on a plant again
        except NonFinite as err:
            raise NonFinite(err.what, index=n) from None
        return out

    def check_networks(self) -> None:
        """Raise :class:`NonFinite` if the actor, the critic or a target holds a non-finite
        entry."""
        for name, t in self.loss.state_dict().items():  # actor, critic and both targets
            if t.is_floating_point() and not torch.isfinite(t).all():
                raise NonFinite(f"non-finite network entry {name}")

    def scale_lr(self, factor: float) -> None:
        """Multiply both learning rates by ``factor`` (``optim.lr_after_solve``)."""
        for opt in (self.opt_actor, self.opt_critic):
            for group in opt.param_groups:
                group["lr"] *= factor

    def load_networks(self, state: dict) -> None:
        """Actor, critic and their targets from a checkpoint (``init_from``: re-learning
        starts from a trained run's networks, with fresh optimisers and replay)."""
        self.agent.actor_net.load_state_dict(state["actor"])
        self.agent.critic_net.load_state_dict(state["critic"])
        self.loss.load_state_dict(state["loss"])

    def state_dict(self) -> dict:
        return {
            "actor": self.agent.actor_net.state_dict(),
            "critic": self.agent.critic_net.state_dict(),
            "loss": self.loss.state_dict(),
            "opt_actor": self.opt_actor.state_dict(),
            "opt_critic": self.opt_critic.state_dict(),
            "updater_counter": int(getattr(self.target_updater, "counter", 0)),
            "replay": replay_state_dict(self.replay),
        }

    def load_state_dict(self, state: dict) -> None:
        self.load_networks(state)
        self.opt_actor.load_state_dict(state["opt_actor"])
        self.opt_critic.load_state_dict(state["opt_critic"])
        if hasattr(self.target_updater, "counter"):
            self.target_updater.counter = int(state["updater_counter"])
        load_replay_state_dict(self.replay, state["replay"])


def _check_losses(out: TensorDictBase, *, index: int) -> None:
    keys = [k for k in _WATCHED if k in out.keys()]
    values = torch.stack([out[k].detach().float().reshape(()) for k in keys])
    if not torch.isfinite(values).all():
        bad = [k for k, v in zip(keys, values.tolist(), strict=True) if not math.isfinite(v)]
        raise NonFinite(f"non-finite {', '.join(bad)}", index=index)
