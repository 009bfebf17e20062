"""TorchRL's ``DDPGLoss`` without its functional parameter swaps on the hot path.

``DDPGLoss`` keeps every network's parameters in a ``TensorDictParams`` and, for each
of its four network calls per update (critic, target actor and target critic, actor,
critic again with detached parameters), swaps them into the module and back
(``to_module``). For the live networks the swap puts back the very tensors the module
already holds; for the targets it puts in the target copies. On the 64-64 networks of
the defaults these swaps and the tensordict bookkeeping around them are about 40 % of
an update (``benchmarks/update_cost.py``, ``benchmarks/profile_training.py``).

:class:`DirectDDPGLoss` is a ``DDPGLoss`` (same constructor, parameters, target
parameters, ``SoftUpdate`` / ``HardUpdate``, ``state_dict``, value estimator and
``"td_error"`` priority) whose :meth:`~DirectDDPGLoss.forward` calls the networks
directly: the live modules as they are, and two target modules bound once to the
loss's target parameters (the very tensors the target updater writes in place, so no
copy is ever made). The actor's loss goes through the live critic; the detachment
``DDPGLoss`` gets from detached critic parameters comes from the update backpropagating
each loss into its own network only (``inputs=`` in
:func:`~torchrl_pc.agents.ddpg.ddpg_update`). Same numbers as ``DDPGLoss`` on the same
batch, losses, priorities, gradients and batch-norm statistics (a test).

It needs TD(0) targets, the only estimator the recipe uses, and the plain
``TensorDictModule`` / ``ValueOperator`` over one ``nn.Module`` that
:func:`~torchrl_pc.agents.make_agent` builds. A recurrent actor (``agent.memory=gru``,
:mod:`~torchrl_pc.agents.memory`) acts one step from the replayed state, its target one
step from the replayed successor state.
"""

from __future__ import annotations

import copy

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.objectives import DDPGLoss
from torchrl.objectives.utils import distance_loss
from torchrl.objectives.value import TD0Estimator
from torchrl_pc.validation import ValidationError

__all__ = ["DirectDDPGLoss"]


class DirectDDPGLoss(DDPGLoss):
    """``DDPGLoss`` whose forward calls the networks without parameter swaps.

    Takes ``DDPGLoss``'s arguments; call :meth:`make_value_estimator` with TD(0) as for
    ``DDPGLoss``. Train with per-network backward passes (``ddpg_update`` does).

    Examples
    --------
    >>> from torchrl.objectives import ValueEstimators
    >>> from torchrl_pc.agents import make_agent
    >>> from torchrl_pc.envs import ProcessControlEnv
    >>> from torchrl_pc.plants import paper_machine
    >>> env = ProcessControlEnv(paper_machine(), batch_size=[8], seed=0)
    >>> agent = make_agent(env)
    >>> loss = DirectDDPGLoss(agent.actor, agent.critic, delay_actor=True, delay_value=True)
    >>> loss.make_value_estimator(ValueEstimators.TD0, gamma=0.9)
    >>> batch = env.rollout(4, agent.policy).reshape(-1)
    >>> sorted(k for k in loss(batch).keys() if k.startswith("loss"))
    ['loss_actor', 'loss_value']
    """

    def __init__(self, actor_network, value_network, **kwargs):
        super().__init__(actor_network, value_network, **kwargs)
        if self.reduction != "mean":
            raise ValidationError(
                f"DirectDDPGLoss: reduction={self.reduction!r}, it reduces as 'mean' only "
                "(the recipe's); use DDPGLoss for others"
            )
        for name in ("actor_network", "value_network"):
            live = dict(getattr(self, f"{name}_params").flatten_keys(".").items())
            held = dict(getattr(self, name).named_parameters())
            held.update(getattr(self, name).named_buffers())
            # Parameters: the same objects; buffers (batch-norm statistics): the same memory.
            if live.keys() != held.keys() or any(not _same(live[k], held[k]) for k in live):
                raise TypeError(
                    f"DirectDDPGLoss: the {name}'s parameters are not the ones the loss "
                    "holds (this torchrl release stores them differently); use DDPGLoss"
                )
        self._bound: dict[str, torch.nn.Module] = {}

    # ------------------------------------------------------------------ targets
    def _target(self, name: str) -> torch.nn.Module:
        """The target copy of network ``name``, bound to the loss's target parameters."""
        module = self._bound.get(name)
        if module is None:
            module = copy.deepcopy(getattr(self, name).module)
            for key, tensor in getattr(self, f"target_{name}_params").flatten_keys(".").items():
                owner_path, _, leaf = key.removeprefix("module.").rpartition(".")
                owner = module.get_submodule(owner_path)
                if leaf in owner._parameters:  # the target is a buffer, not a Parameter
                    del owner._parameters[leaf]
                owner._buffers[leaf] = tensor
                setattr(owner, leaf, tensor)  # through its __setattr__: nn.GRU's weight list
            self._bound[name] = module
        live = getattr(self, name).module
        if module.training != live.training:
            module.train(live.training)
        return module

    # Target updates and in-place loads keep the bound tensors; what replaces them
    # (a device or dtype move, an assigning load) rebinds at the next forward.
    def _apply(self, *args, **kwargs):
        self._bound = {}
        return super()._apply(*args, **kwargs)

    def load_state_dict(self, *args, **kwargs):
        self._bound = {}
        return super().load_state_dict(*args, **kwargs)

    # ------------------------------------------------------------------ loss
    def forward(self, tensordict: TensorDictBase) -> TensorDict:
        """The DDPG losses on a replay batch; writes ``"td_error"`` (the priority).

        Same keys and values as ``DDPGLoss.forward``; the actor's loss carries the
        critic's graph too, so backpropagate each loss into its own network's
        parameters only.
        """
        estimator = self.value_estimator
        if not isinstance(estimator, TD0Estimator):
            raise TypeError(
                f"DirectDDPGLoss computes TD(0) targets, the loss has {type(estimator).__name__}"
            )
        actor = self.actor_network.module
        critic = self.value_network.module
        obs = tensordict.get(self.actor_network.in_keys[0]).detach()  # as DDPGLoss's copies
        action = tensordict.get(self.actor_network.out_keys[0]).detach()
        weights = self._maybe_get_priority_weight(tensordict)
        # Critic: Q(s, a) against r + gamma (1 - terminated) Q'(s', mu'(s')).
        pred = critic(obs, action).squeeze(-1)
        nxt = tensordict.get("next")
        next_obs = nxt.get(self.actor_network.in_keys[0])
        recurrent = len(self.actor_network.in_keys) > 1  # (obs, state, is_init): memory
        with torch.no_grad():
            if recurrent:  # the target actor one step on from the stored successor state
                state_key = self.actor_network.in_keys[1]
                next_init = torch.zeros_like(tensordict.get("is_init"))
                next_action = self._target("actor_network")(
                    next_obs, nxt.get(state_key), next_init
                )[0]
            else:
                next_action = self._target("actor_network")(next_obs)
            q_next = self._target("value_network")(next_obs, next_action)
            not_term = (~nxt.get(self.tensor_keys.terminated)).to(q_next.dtype)
            target = nxt.get(self.tensor_keys.reward) + estimator.gamma * not_term * q_next
            target = target.squeeze(-1)
        loss_value = _mean(distance_loss(pred, target, loss_function=self.loss_function), weights)
        td_error = (pred - target).detach().pow(2)
        tensordict.set(self.tensor_keys.priority, td_error, inplace=True)
        # Actor: -Q(s, mu(s)).
        if recurrent:  # one step from the state the actor had when it acted
            state = tensordict.get(state_key).detach()
            pi = actor(obs, state, tensordict.get("is_init"))[0]
        else:
            pi = actor(obs)
        loss_actor = _mean(-critic(obs, pi).squeeze(-1), weights)
        pred = pred.detach()
        return TensorDict(
            {
                "loss_actor": loss_actor,
                "loss_value": loss_value,
                "td_error": td_error,
                "pred_value": pred,
                "target_value": target,
                "target_value_max": target.max(),
                "pred_value_max": pred.max(),
            },
            batch_size=[],
        )


def _same(a: torch.Tensor, b: torch.Tensor) -> bool:
    if isinstance(b, torch.nn.Parameter):
        return a is b
    return a.data_ptr() == b.data_ptr() and a.shape == b.shape


def _mean(loss: torch.Tensor, weights: torch.Tensor | None) -> torch.Tensor:
    """TorchRL's ``reduction="mean"``: importance-weighted ``sum(w l) / sum(w)``."""
    if weights is None:
        return loss.mean()
    return (loss * weights.reshape(loss.shape)).sum() / weights.sum()
