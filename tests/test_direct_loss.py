"""The swap-free DDPG loss and the flat soft update give TorchRL's numbers exactly."""

import pytest
import torch
from torchrl.objectives import SoftUpdate

from torchrl_pc.agents import AgentConfig, make_agent
from torchrl_pc.agents.ddpg import FlatSoftUpdate, ddpg_update, make_loss, make_target_updater
from torchrl_pc.agents.direct_loss import DirectDDPGLoss
from torchrl_pc.envs import ProcessControlEnv
from torchrl_pc.plants import paper_machine
from torchrl_pc.training.builders import make_optimizers

SMALL = AgentConfig()
PAPER_BN = AgentConfig(
    actor_hidden=[40, 30],
    critic_hidden=[40, 30],
    actor_batch_norm=True,
    critic_batch_norm=True,
    critic_action_layer=1,
)


def _train(cfg: AgentConfig, implementation: str, *, updates: int = 6, updater_cls=None):
    torch.manual_seed(0)
    env = ProcessControlEnv(paper_machine(), batch_size=[64], seed=0)
    agent = make_agent(env, cfg)
    loss = make_loss(agent, gamma=0.9, loss_function="l2", implementation=implementation)
    updater = (
        make_target_updater(
            loss, kind="soft", tau=0.05, hard_every=1, implementation=implementation
        )
        if updater_cls is None
        else updater_cls(loss, tau=0.05)
    )
    opt_a, opt_c = make_optimizers(loss, actor_lr=1e-3, critic_lr=1e-3, critic_weight_decay=1e-4)
    torch.manual_seed(1)
    with torch.no_grad():
        data = env.rollout(8, agent.policy, break_when_any_done=False).reshape(-1)
    data["priority_weight"] = torch.rand(data.shape[0]) + 0.5
    agent.actor_net.train(), agent.critic_net.train()
    record = []
    for i in range(updates):
        batch = data[i * 64 : (i + 1) * 64].clone()
        out = ddpg_update(loss, batch, opt_actor=opt_a, opt_critic=opt_c, grad_clip=1.0)
        updater.step()
        record.append({k: out[k].detach().clone() for k in out.keys()})
        record[-1]["priority"] = batch["td_error"].clone()
    return record, loss.state_dict(), loss


@pytest.mark.parametrize("cfg", [SMALL, PAPER_BN], ids=["fast", "400-300-bn-layout"])
def test_direct_loss_gives_ddpgloss_numbers_update_after_update(cfg):
    ref, ref_state, _ = _train(cfg, "torchrl")
    got, state, loss = _train(cfg, "direct")
    assert isinstance(loss, DirectDDPGLoss)
    for a, b in zip(ref, got, strict=True):
        assert a.keys() == b.keys()
        for k in a:
            torch.testing.assert_close(b[k], a[k], rtol=0, atol=1e-6, msg=k)
    # networks, targets and batch-norm statistics after the updates
    assert ref_state.keys() == state.keys()
    for k in ref_state:
        torch.testing.assert_close(state[k], ref_state[k], rtol=0, atol=1e-6, msg=k)


def test_direct_loss_leaves_the_critic_alone_in_the_actor_loss():
    torch.manual_seed(0)
    env = ProcessControlEnv(paper_machine(), batch_size=[16], seed=0)
    agent = make_agent(env)
    loss = make_loss(agent, gamma=0.9, loss_function="l2", implementation="direct")
    with torch.no_grad():
        batch = env.rollout(4, agent.policy, break_when_any_done=False).reshape(-1)
    # lr 0: the update computes its gradients and moves nothing
    opt_a, opt_c = make_optimizers(loss, actor_lr=0.0, critic_lr=0.0, critic_weight_decay=0.0)
    critic_params = opt_c.param_groups[0]["params"]
    expected = torch.autograd.grad(loss(batch.clone())["loss_value"], critic_params)
    ddpg_update(loss, batch, opt_actor=opt_a, opt_critic=opt_c, grad_clip=None)
    for g, p in zip(expected, critic_params, strict=True):
        torch.testing.assert_close(p.grad, g, rtol=0, atol=1e-7)  # the actor's loss adds nothing
    assert all(p.grad is not None for p in opt_a.param_groups[0]["params"])


def test_flat_soft_update_moves_the_targets_as_softupdate_does():
    _, ref_state, _ = _train(SMALL, "torchrl", updater_cls=SoftUpdate)
    _, state, _ = _train(SMALL, "torchrl", updater_cls=FlatSoftUpdate)
    for k in ref_state:
        torch.testing.assert_close(state[k], ref_state[k], rtol=0, atol=0, msg=k)
    targets = [k for k in state if k.startswith("target_")]
    assert targets  # and they did move from the live copies' initial values
    assert any(not torch.equal(state[k], state[k.removeprefix("target_")]) for k in targets)


def test_direct_loss_refuses_other_value_estimators():
    from torchrl.objectives import ValueEstimators

    env = ProcessControlEnv(paper_machine(), batch_size=[4], seed=0)
    agent = make_agent(env)
    loss = DirectDDPGLoss(agent.actor, agent.critic, delay_actor=True, delay_value=True)
    loss.make_value_estimator(ValueEstimators.TDLambda, gamma=0.9, lmbda=0.9)
    with torch.no_grad():
        batch = env.rollout(2, agent.policy).reshape(-1)
    with pytest.raises(TypeError, match="TD\\(0\\)"):
        loss(batch)


def test_bad_loss_implementation_names_the_key():
    env = ProcessControlEnv(paper_machine(), batch_size=[4], seed=0)
    with pytest.raises(ValueError, match="loss.implementation='fast'"):
        make_loss(make_agent(env), gamma=0.9, loss_function="l2", implementation="fast")


@pytest.mark.parametrize("assign", [False, True], ids=["in-place", "assign"])
def test_direct_loss_follows_a_loaded_state(assign):
    """A checkpoint loaded into the loss (in place, or replacing the tensors) moves the
    bound target copies with it: the same losses as TorchRL's with that state."""
    torch.manual_seed(0)
    env = ProcessControlEnv(paper_machine(), batch_size=[32], seed=0)
    with torch.no_grad():
        batch = env.rollout(3, make_agent(env).policy, break_when_any_done=False).reshape(-1)
    losses = {}
    for impl in ("torchrl", "direct"):
        torch.manual_seed(0)
        loss = make_loss(make_agent(env), gamma=0.9, loss_function="l2", implementation=impl)
        make_target_updater(loss, kind="soft", tau=0.05, hard_every=1, implementation=impl)
        loss(batch.clone())  # binds the direct loss's target copies
        state = {
            k: v + 0.01 if k.startswith("target_") else v for k, v in loss.state_dict().items()
        }
        loss.load_state_dict(state, assign=assign)
        losses[impl] = loss(batch.clone())
    for k in ("loss_value", "loss_actor", "td_error"):
        torch.testing.assert_close(losses["direct"][k], losses["torchrl"][k], rtol=0, atol=1e-6)


def test_direct_loss_refuses_a_reduction_it_does_not_compute():
    env = ProcessControlEnv(paper_machine(), batch_size=[4], seed=0)
    agent = make_agent(env)
    with pytest.raises(ValueError, match="reduction='sum'"):
        DirectDDPGLoss(
            agent.actor, agent.critic, delay_actor=True, delay_value=True, reduction="sum"
        )
