"""The DDPG agent from TorchRL parts: actor, critic, exploration, loss, target updates.

- :func:`make_agent`: actor (``TensorDictModule`` over :class:`ActorNet`), critic
  (``ValueOperator`` over :class:`CriticNet`), and the exploration policy
  (actor followed by TorchRL's Ornstein-Uhlenbeck or Gaussian module, which
  clips to the action bounds).
- :func:`make_loss`: TorchRL's ``DDPGLoss`` with target actor and critic and a
  TD(0) estimator; the inverted-gradient hook lives in the actor, so the loss is
  TorchRL's own, unchanged.
- :func:`make_target_updater`: ``SoftUpdate`` (tau) or ``HardUpdate`` (copy every
  K updates, the paper's "once in 500 iterations").
- :class:`NoiseSchedule`: anneals the exploration scale linearly with frames.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModule, TensorDictSequential
from torchrl.modules import AdditiveGaussianModule, OrnsteinUhlenbeckProcessModule, ValueOperator
from torchrl.objectives import DDPGLoss, HardUpdate, SoftUpdate, ValueEstimators

from torchrl_pc.agents.config import LOSS_IMPLEMENTATIONS, AgentConfig
from torchrl_pc.agents.direct_loss import DirectDDPGLoss
from torchrl_pc.agents.memory import STATE_KEY, RecurrentActorNet
from torchrl_pc.agents.networks import ActorNet, CriticNet
from torchrl_pc.envs.process_control import ProcessControlEnv
from torchrl_pc.validation import check_choice, check_memory_fits, check_target_update
from torchrl_pc.validation import ValidationError

__all__ = [
    "Agent",
    "make_agent",
    "make_loss",
    "make_target_updater",
    "NoiseSchedule",
    "ddpg_update",
]


@dataclass
class Agent:
    """The agent's modules: ``actor`` and ``critic`` (TensorDict modules),
    ``policy`` (actor + exploration, for collection) and ``noise`` (the
    exploration module, whose ``eps`` :class:`NoiseSchedule` anneals)."""

    actor: TensorDictModule
    critic: ValueOperator
    policy: TensorDictSequential
    noise: torch.nn.Module
    actor_net: ActorNet | RecurrentActorNet
    critic_net: CriticNet

    @property
    def memory(self) -> str:
        """The actor's memory, as ``agent.memory`` names it (``none`` or ``gru``)."""
        return "gru" if isinstance(self.actor_net, RecurrentActorNet) else "none"

    @property
    def recurrent(self) -> bool:
        """Whether the actor carries a state (``agent.memory``)."""
        return self.memory != "none"


def _u_prev_index(env: ProcessControlEnv, cfg: AgentConfig) -> int | None:
    """Where ``u_{t-1}`` sits in the observation, for the velocity-form actor."""
    if cfg.max_move is None:
        return None
    block = env.observation_layout.get("u_history")
    if block is None:
        raise ValidationError(
            f"agent.max_move={cfg.max_move} (velocity-form actor) adds its move to u_(t-1): "
            "the env must observe it, set env.history_u >= 1"
        )
    return block.start


def make_agent(env: ProcessControlEnv, cfg: AgentConfig | None = None) -> Agent:
    """Build actor, critic and exploration policy for ``env``.

    Examples
    --------
    >>> from torchrl_pc.plants import paper_machine
    >>> env = ProcessControlEnv(paper_machine(), batch_size=[4])
    >>> agent = make_agent(env)
    >>> agent.policy(env.reset())["action"].shape
    torch.Size([4, 1])
    """
    cfg = cfg or AgentConfig()
    loc, scale = env.observation_loc, env.observation_scale
    low, high = env.u_box.low.float(), env.u_box.high.float()
    shared = {
        "hidden": cfg.actor_hidden,
        "action_mode": cfg.action_mode,
        "invert_margin": cfg.invert_margin,
        "init_scale": cfg.init_scale,
        "max_move": cfg.max_move,
        "u_prev_index": _u_prev_index(env, cfg),
    }
    if cfg.memory == "gru":
        actor_net = RecurrentActorNet(loc, scale, low, high, memory_size=cfg.memory_size, **shared)
        actor = TensorDictModule(
            actor_net,
            in_keys=["observation", STATE_KEY, "is_init"],
            out_keys=["action", ("next", STATE_KEY)],
        )
    else:
        actor_net = ActorNet(loc, scale, low, high, batch_norm=cfg.actor_batch_norm, **shared)
        actor = TensorDictModule(actor_net, in_keys=["observation"], out_keys=["action"])
    critic_net = CriticNet(
        loc,
        scale,
        low,
        high,
        hidden=cfg.critic_hidden,
        batch_norm=cfg.critic_batch_norm,
        action_layer=cfg.critic_action_layer,
        init_scale=cfg.init_scale,
    )
    critic = ValueOperator(
        critic_net, in_keys=["observation", "action"], out_keys=["state_action_value"]
    )
    sigma = cfg.sigma_init * (high - low)  # action units, per input
    # The modules' own annealing (``step``) is never called: NoiseSchedule sets their
    # multiplier (``eps`` / ``sigma``, 1 until then) from the frames collected.
    if cfg.exploration == "ou":
        # dt = 1: one noise step per plant sample (TorchRL's default dt = 0.01 is tiny).
        noise = OrnsteinUhlenbeckProcessModule(
            spec=env.action_spec, theta=cfg.ou_theta, sigma=sigma, dt=1.0, safe=True
        )
    else:
        noise = AdditiveGaussianModule(spec=env.action_spec, safe=True)
        noise.std = sigma  # the module's buffer, per input, in action units
    policy = TensorDictSequential(actor, noise)
    return Agent(actor, critic, policy, noise, actor_net, critic_net)


class NoiseSchedule:
    """Linear annealing of the exploration scale from ``sigma_init`` to ``sigma_end``.

    Sets the exploration module's multiplier so that its scale, as a fraction of
    the action range, is ``sigma_init`` at frame 0 and ``sigma_end`` from
    ``anneal_frames`` on. (Both TorchRL modules anneal through a Python-looped
    ``step(n)``; setting the multiplier directly costs nothing.)
    """

    def __init__(self, noise: torch.nn.Module, cfg: AgentConfig):
        self.noise, self.cfg = noise, cfg
        self.attr = "eps" if hasattr(noise, "eps") else "sigma"
        self.cap: float | None = None  # an upper limit set with :meth:`limit`
        self.update(0)

    def limit(self, sigma: float | None) -> None:
        """Never exceed ``sigma`` from now on (``None`` lifts the limit)."""
        self.cap = sigma

    def sigma_at(self, frames: int) -> float:
        c = self.cfg
        frac = min(max(frames, 0) / c.sigma_anneal_frames, 1.0)
        sigma = c.sigma_init + frac * (c.sigma_end - c.sigma_init)
        return sigma if self.cap is None else min(sigma, self.cap)

    def update(self, frames: int) -> float:
        sigma = self.sigma_at(frames)
        mult = sigma / self.cfg.sigma_init if self.cfg.sigma_init > 0 else 0.0
        getattr(self.noise, self.attr).data.fill_(mult)
        return sigma


def make_loss(agent: Agent, *, gamma: float, loss_function: str, implementation: str) -> DDPGLoss:
    """TorchRL's ``DDPGLoss`` with target actor and target critic, TD(0) targets.

    ``implementation="direct"`` gives :class:`~torchrl_pc.agents.direct_loss.DirectDDPGLoss`
    (the same loss without the parameter swaps of its forward), ``"torchrl"``
    ``DDPGLoss`` itself. The loss writes the *squared* TD error to ``"td_error"`` (the
    priority) and weights each sample by ``"priority_weight"`` when the batch carries one.
    """
    if not 0.0 <= gamma <= 1.0:
        raise ValidationError(f"gamma must be in [0, 1], got {gamma}")
    check_choice("loss.implementation", implementation, LOSS_IMPLEMENTATIONS)
    check_memory_fits(agent.memory, loss_implementation=implementation, collector_trim=False)
    cls = DirectDDPGLoss if implementation == "direct" else DDPGLoss
    loss = cls(
        agent.actor, agent.critic, loss_function=loss_function, delay_actor=True, delay_value=True
    )
    loss.make_value_estimator(ValueEstimators.TD0, gamma=gamma)
    return loss


class FlatSoftUpdate(SoftUpdate):
    """TorchRL's ``SoftUpdate`` whose :meth:`step` is one ``foreach`` lerp over flat lists.

    ``SoftUpdate.step`` walks tensordicts of sources and targets and lerps leaf by leaf
    (0.2-0.3 ms per update on the 64-64 networks, a tenth of an update); this takes the
    same pairs, every parameter of the actor and the critic and its target copy, once
    at construction and updates them in one call: the same numbers (a test). Like
    ``SoftUpdate``'s own cached tensordicts, the lists hold the loss's tensors: build a
    new updater if the loss is moved to another device.
    """

    def __init__(self, loss_module: DDPGLoss, *, tau: float):
        super().__init__(loss_module, tau=tau)
        sources, targets = [], []
        for name in ("actor_network", "value_network"):
            src = getattr(loss_module, f"{name}_params").flatten_keys(".")
            tgt = getattr(loss_module, f"target_{name}_params").flatten_keys(".")
            for key, param in src.items():
                if isinstance(param, torch.nn.Parameter):  # SoftUpdate's rule: no buffers
                    sources.append(param.data)
                    targets.append(tgt[key].data)
        self._flat = (sources, targets)

    def step(self) -> None:
        sources, targets = self._flat
        torch._foreach_lerp_(targets, sources, 1.0 - self.eps)


def make_target_updater(
    loss: DDPGLoss, *, kind: str, tau: float, hard_every: int, implementation: str
):
    """``SoftUpdate`` with rate ``tau`` (:class:`FlatSoftUpdate` with
    ``implementation="direct"``, TorchRL's own with ``"torchrl"``) or ``HardUpdate``
    every ``hard_every`` updates.

    Call ``.step()`` after each optimisation step.
    """
    check_choice("loss.implementation", implementation, LOSS_IMPLEMENTATIONS)
    check_target_update(kind, tau, hard_every)
    if kind == "soft":
        return (FlatSoftUpdate if implementation == "direct" else SoftUpdate)(loss, tau=tau)
    return HardUpdate(loss, value_network_update_interval=hard_every)


def ddpg_update(
    loss: DDPGLoss,
    batch: TensorDictBase,
    *,
    opt_actor: torch.optim.Optimizer,
    opt_critic: torch.optim.Optimizer,
    grad_clip: float | None,
) -> TensorDictBase:
    """One DDPG gradient step on a sampled ``batch``: both losses, both optimisers.

    The critic regresses on the TD(0) target of the target networks and the actor
    ascends ``Q(s, pi(s))`` through its action hook (eq 5); ``grad_clip`` (or None)
    clips each network's gradient norm. Writes ``"td_error"`` into ``batch`` (the
    new priority) and returns the loss tensordict. Target updates and priorities
    are the caller's (:meth:`torchrl_pc.training.run.TrainingRun.update`).
    """
    out = loss(batch)
    critic_params = opt_critic.param_groups[0]["params"]
    actor_params = opt_actor.param_groups[0]["params"]
    opt_critic.zero_grad(set_to_none=True)
    opt_actor.zero_grad(set_to_none=True)
    # Each loss into its own network only: the actor's loss flows through the critic
    # (DirectDDPGLoss) but must not move it.
    torch.autograd.backward(out["loss_value"], inputs=critic_params)
    torch.autograd.backward(out["loss_actor"], inputs=actor_params)
    if grad_clip is not None:
        for params in (critic_params, actor_params):
            torch.nn.utils.clip_grad_norm_(params, grad_clip)
    opt_critic.step()
    opt_actor.step()
    return out
