import pytest
import torch
from torchrl.modules import RandomPolicy

from torchrl_pc.agents import (
    AgentConfig,
    ExportedPolicy,
    NoiseSchedule,
    make_agent,
    make_loss,
    make_target_updater,
)
from torchrl_pc.agents.ddpg import ddpg_update
from torchrl_pc.envs import ProcessControlEnv
from torchrl_pc.plants import distillation_column, paper_machine
from torchrl_pc.training import export_policy, load_policy
from torchrl_pc.training.builders import make_optimizers, make_replay_buffer
from torchrl_pc.training.config import ReplayConfig
from torchrl_pc.training.learner import REPLAY_KEYS


def _setup(kind="soft", tau=0.1, hard_every=3, prioritized=True, plant=None, **agent_kw):
    torch.manual_seed(0)
    env = ProcessControlEnv(plant or paper_machine(), batch_size=[16], seed=0)
    agent = make_agent(env, AgentConfig(actor_hidden=[16, 16], critic_hidden=[16, 16], **agent_kw))
    loss = make_loss(agent, gamma=0.9, loss_function="l2", implementation="direct")
    updater = make_target_updater(
        loss, kind=kind, tau=tau, hard_every=hard_every, implementation="direct"
    )
    opt_a, opt_c = make_optimizers(loss, actor_lr=1e-2, critic_lr=1e-2, critic_weight_decay=0.0)
    rb = make_replay_buffer(ReplayConfig(size=1000, batch_size=64, prioritized=prioritized), seed=0)
    data = env.rollout(20, RandomPolicy(env.action_spec), break_when_any_done=False)
    rb.extend(data.reshape(-1).select(*REPLAY_KEYS))
    return env, agent, loss, updater, opt_a, opt_c, rb


def _update(loss, updater, opt_a, opt_c, rb, sample=None):
    """The loop's own update step (``TrainingRun.update`` does the same per sample)."""
    sample = rb.sample() if sample is None else sample
    ddpg_update(loss, sample, opt_actor=opt_a, opt_critic=opt_c, grad_clip=None)
    rb.update_tensordict_priority(sample)
    updater.step()
    return sample


def _flat(td):
    return torch.cat([v.detach().flatten().float() for v in td.values(True, True)])


def test_one_soft_update_moves_nets_and_targets_by_tau():
    env, agent, loss, updater, opt_a, opt_c, rb = _setup("soft", tau=0.1)
    a0, c0 = _flat(loss.actor_network_params), _flat(loss.value_network_params)
    ta0, tc0 = _flat(loss.target_actor_network_params), _flat(loss.target_value_network_params)
    assert torch.equal(a0, ta0) and torch.equal(c0, tc0)
    _update(loss, updater, opt_a, opt_c, rb)
    a1, c1 = _flat(loss.actor_network_params), _flat(loss.value_network_params)
    ta1, tc1 = _flat(loss.target_actor_network_params), _flat(loss.target_value_network_params)
    assert not torch.equal(a0, a1) and not torch.equal(c0, c1)
    assert torch.allclose(ta1, 0.9 * ta0 + 0.1 * a1, atol=1e-6)
    assert torch.allclose(tc1, 0.9 * tc0 + 0.1 * c1, atol=1e-6)
    # the live actor module (used by the collector) is the one being trained
    live = {p.data_ptr() for p in agent.actor_net.parameters()}
    trained = {
        p.data_ptr()
        for p in loss.actor_network_params.values(True, True)
        if isinstance(p, torch.nn.Parameter)
    }
    assert live == trained


def test_hard_update_copies_every_k():
    env, agent, loss, updater, opt_a, opt_c, rb = _setup("hard", hard_every=3)
    ta0 = _flat(loss.target_actor_network_params)
    _update(loss, updater, opt_a, opt_c, rb)
    _update(loss, updater, opt_a, opt_c, rb)
    assert torch.equal(_flat(loss.target_actor_network_params), ta0)
    _update(loss, updater, opt_a, opt_c, rb)
    assert torch.equal(_flat(loss.target_actor_network_params), _flat(loss.actor_network_params))
    assert torch.equal(_flat(loss.target_value_network_params), _flat(loss.value_network_params))


def test_priorities_follow_td_error():
    env, agent, loss, updater, opt_a, opt_c, rb = _setup()
    sample = rb.sample()
    idx = sample["index"]
    before = torch.as_tensor(rb.sampler._sum_tree[idx]).clone()
    out = loss(sample)
    rb.update_tensordict_priority(sample)
    after = torch.as_tensor(rb.sampler._sum_tree[idx])
    assert not torch.allclose(before, after)
    td = out["td_error"].detach()
    # priority = (td_error + eps)^alpha, td_error being the squared TD error
    uniq = {int(i): float(v) for i, v in zip(idx, td, strict=True)}
    for i, v in list(uniq.items())[:5]:
        assert float(rb.sampler._sum_tree[i]) == pytest.approx((v + 1e-8) ** 0.6, rel=1e-4)
    assert "priority_weight" in sample.keys()


def test_uniform_buffer_and_mimo_update():
    env, agent, loss, updater, opt_a, opt_c, rb = _setup(
        prioritized=False, plant=distillation_column()
    )
    c0 = _flat(loss.value_network_params)
    sample = rb.sample()
    out = loss(sample)
    (out["loss_value"] + out["loss_actor"]).backward()
    opt_c.step()
    assert not torch.equal(c0, _flat(loss.value_network_params))
    assert agent.policy(env.reset())["action"].shape == (16, 2)


def test_exploration_clipped_and_annealed():
    env = ProcessControlEnv(paper_machine(), batch_size=[512], seed=0)
    cfg = AgentConfig(sigma_init=0.5, sigma_end=0.1, sigma_anneal_frames=100)
    agent = make_agent(env, cfg)
    sched = NoiseSchedule(agent.noise, cfg)
    td = env.reset()
    a = agent.policy(td.clone())["action"]
    assert (a >= 0).all() and (a <= 100).all()
    assert sched.sigma_at(0) == 0.5 and sched.sigma_at(50) == pytest.approx(0.3)
    assert sched.update(1000) == pytest.approx(0.1)
    assert agent.noise.eps.item() == pytest.approx(0.2)


def test_batch_norm_nets_act_on_batch_of_one_in_eval():
    env = ProcessControlEnv(paper_machine(), batch_size=[1], seed=0)
    cfg = AgentConfig(actor_batch_norm=True, critic_batch_norm=True, critic_action_layer=1)
    agent = make_agent(env, cfg)
    assert any(isinstance(m, torch.nn.BatchNorm1d) for m in agent.critic_net.modules())
    agent.actor_net.eval()
    assert agent.actor_net(env.reset()["observation"]).shape == (1, 1)


def test_velocity_form_actor_moves_from_the_previous_input(tmp_path):
    env = ProcessControlEnv(distillation_column(), batch_size=[8], history_u=2, seed=0)
    cfg = AgentConfig(actor_hidden=[16], critic_hidden=[16], max_move=0.1, init_scale=1.0)
    agent = make_agent(env, cfg)
    net = agent.actor_net
    td = env.reset()
    obs = td["observation"]
    u_prev = obs[:, env.observation_layout["u_history"]][:, :2]
    u = net.action(obs)
    move = u - u_prev
    assert move.abs().max() <= 0.1 * 50.0 + 1e-4 and move.abs().max() > 0.1  # moves, bounded
    z = net.head(net.body(net.normalize(obs)))
    assert torch.allclose(move, 5.0 * torch.tanh(z), atol=1e-5)
    assert torch.allclose(ExportedPolicy(net)(obs), u.clamp(0.0, 50.0), atol=1e-6)
    paths = export_policy(net, tmp_path)  # torch.export and ONNX keep the velocity form
    for path in paths.values():
        assert torch.allclose(load_policy(path)(obs), u.clamp(0.0, 50.0), atol=1e-5)
    with pytest.raises(ValueError, match="history_u >= 1"):
        make_agent(ProcessControlEnv(paper_machine(), batch_size=[2]), AgentConfig(max_move=0.1))
    with pytest.raises(ValueError, match="agent.max_move"):
        make_agent(env, AgentConfig(max_move=0.0))
