"""A policy with memory (``agent.memory=gru``): TorchRL's GRU as the actor, its state
carried by the collector, stored in the replay, trained from it, exported, resumed."""

import pytest
import torch
from tensordict import TensorDict
from torchrl.collectors import Collector
from torchrl.envs import TransformedEnv

from torchrl_pc.agents import AgentConfig, make_agent, make_loss, make_target_updater
from torchrl_pc.agents.memory import STATE_KEY, RecurrentActorNet
from torchrl_pc.envs import ProcessControlEnv
from torchrl_pc.plants import paper_machine
from torchrl_pc.run_record import StatefulPolicy
from torchrl_pc.training import export_policy, load_checkpoint, load_policy, make_config, train

from test_reliability import _cfg, _numbers


def _agent(n=4, seed=0, **kw):
    torch.manual_seed(seed)
    env = ProcessControlEnv(paper_machine(), batch_size=[n], seed=seed, history_u=2)
    cfg = AgentConfig(memory="gru", memory_size=8, actor_hidden=[16], critic_hidden=[16], **kw)
    return env, make_agent(env, cfg)


def _batch(env, agent, frames=32):
    tenv = TransformedEnv(env, agent.actor_net.primer())
    collector = Collector(tenv, agent.policy, frames_per_batch=frames, total_frames=-1)
    batch = next(iter(collector))
    collector.shutdown()
    return batch


def test_the_step_is_torchrl_grus_own_single_step():
    """RecurrentActorNet's tensor step equals GRUModule's tensordict forward (state zeroed
    where an episode starts), so the exported graph computes what TorchRL's module does."""
    net = RecurrentActorNet(torch.zeros(3), torch.ones(3), torch.zeros(1), torch.ones(1),
                            memory_size=5, hidden=[8])  # fmt: skip
    obs, state = torch.randn(6, 3), torch.randn(6, 1, 5)
    is_init = torch.tensor([[True], [False], [True], [False], [False], [True]])
    td = TensorDict({"obs_n": net.normalize(obs), STATE_KEY: state, "is_init": is_init}, [6])
    ref = net.gru(td)[("next", STATE_KEY)]
    _, nxt = net.action(obs, state, is_init)
    assert torch.allclose(nxt, ref, atol=1e-6)
    assert not torch.allclose(nxt[1], net.action(obs, torch.zeros_like(state), is_init)[1][1])


def test_the_collector_carries_the_state_the_actor_acted_from():
    env, agent = _agent()
    b = _batch(env, agent)  # [4 plants, 8 steps]
    h, h_next, init = b[STATE_KEY], b["next", STATE_KEY], b["is_init"]
    assert h.shape == (4, 8, 1, 8) and init[:, 0].all()
    assert torch.equal(h[:, 1:], h_next[:, :-1])  # what it wrote is what it reads next
    assert (h[init.squeeze(-1)] == 0).all()  # a new episode starts from zero
    with torch.no_grad():  # the stored successor is the actor's step from the stored state
        _, again = agent.actor_net(b["observation"][:, 3], h[:, 3], init[:, 3])
    assert torch.allclose(again, h_next[:, 3], atol=1e-6) and h_next.abs().max() > 0


def test_the_loss_trains_the_gru_and_its_target_follows():
    env, agent = _agent()
    loss = make_loss(agent, gamma=0.9, loss_function="l2", implementation="direct")
    updater = make_target_updater(loss, kind="soft", tau=0.5, hard_every=1,
                                  implementation="direct")  # fmt: skip
    batch = _batch(env, agent).reshape(-1)
    gru = agent.actor_net.gru.gru
    before = gru.weight_hh_l0.detach().clone()
    opt = torch.optim.SGD(agent.actor_net.parameters(), lr=1.0)
    out = loss(batch)
    torch.autograd.backward(out["loss_actor"], inputs=list(agent.actor_net.parameters()))
    assert gru.weight_hh_l0.grad.abs().sum() > 0  # through one step from the stored state
    opt.step()
    assert not torch.equal(before, gru.weight_hh_l0)
    args = (batch["observation"], batch[STATE_KEY], batch["is_init"])
    target = loss._target("actor_network")
    live = agent.actor_net.action(*args)[0]
    old = target.action(*args)[0]
    updater.step()
    new = target.action(*args)[0]
    assert not torch.allclose(old, new)  # the target GRU moved with its parameters
    assert (new - live).abs().max() < (old - live).abs().max()


def test_export_and_load_keep_the_state_torch_and_onnx(tmp_path):
    env, agent = _agent(n=3)
    net = agent.actor_net.eval()
    export_policy(net, tmp_path)
    ref = net.controller()
    loaded = [load_policy(tmp_path), load_policy(tmp_path / "policy.onnx")]
    assert all(isinstance(p, StatefulPolicy) and p.memory_size == 8 for p in loaded)
    for p in (ref, *loaded):
        p.reset(3)
    torch.manual_seed(1)
    for step in range(6):
        if step == 4:  # a new batch of episodes starts the state again
            for p in (ref, *loaded):
                p.reset(3)
        obs = torch.rand(3, env.observation_spec["observation"].shape[-1]) * 10
        a = ref(obs)
        for p in loaded:
            assert torch.allclose(p(obs), a.clamp(0, 100), atol=1e-4)


def test_memory_options_are_checked_by_name():
    with pytest.raises(ValueError, match=r"agent.memory.*'none', 'gru'"):
        AgentConfig(memory="lstm")
    with pytest.raises(ValueError, match=r"agent.memory_size"):
        AgentConfig(memory="gru", memory_size=0)
    with pytest.raises(ValueError, match=r"agent.actor_batch_norm=true with agent.memory=gru"):
        AgentConfig(memory="gru", actor_batch_norm=True)
    env, agent = _agent()
    with pytest.raises(ValueError, match=r"loss.implementation=torchrl with agent.memory=gru"):
        make_loss(agent, gamma=0.9, loss_function="l2", implementation="torchrl")
    with pytest.raises(ValueError, match=r"loss.implementation=torchrl with agent.memory=gru"):
        make_config(_cfg(agent={"memory": "gru"}, loss={"implementation": "torchrl"}))
    with pytest.raises(ValueError, match=r"collector.trim=true with agent.memory=gru"):
        make_config(_cfg(agent={"memory": "gru"}, collector={"trim": True},
                         eval={"trim_gain": 0.1}))  # fmt: skip


@pytest.mark.slow
def test_a_run_with_memory_repeats_and_resumes_exactly(tmp_path):
    """A checkpoint (the collector's carried state and the replayed states in it) resumes
    to the uninterrupted run's end, so the same seed gives the same numbers with it too."""
    mem = {"agent": {"memory": "gru", "memory_size": 8}, "checkpoint": {"every_evals": 1}}
    full = train(_cfg(**mem, collector={"total_frames": 2048}), tmp_path / "full",
                 progress=False)  # fmt: skip
    train(_cfg(**mem, collector={"total_frames": 1024}), tmp_path / "part", progress=False)
    resumed = train(_cfg(**mem, collector={"total_frames": 2048}, resume=str(tmp_path / "part")),
                    tmp_path / "part", progress=False)  # fmt: skip
    assert _numbers(full)["last_eval"] == _numbers(resumed)["last_eval"]
    assert full["total_updates"] == resumed["total_updates"] > 0
    a, b = load_checkpoint(tmp_path / "full"), load_checkpoint(tmp_path / "part")
    assert any("gru" in k for k in a["actor"])
    assert all(torch.equal(a["actor"][k], b["actor"][k]) for k in a["actor"])
