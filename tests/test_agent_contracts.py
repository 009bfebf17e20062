"""The agent's contracts, each checked against a value worked out independently: every
``agent.*`` range at its edge, the networks built as configured, actions and exported
policies in engineering units on bounds that do not start at 0, eq (5) with such bounds,
exploration statistics, and the DDPG update's direction."""

import pytest
import torch

from torchrl_pc.agents import AgentConfig, make_agent
from torchrl_pc.agents.ddpg import (
    NoiseSchedule,
    ddpg_update,
    make_loss,
    make_target_updater,
)
from torchrl_pc.agents.inverting_gradients import InvertGradients, invert_gradients
from torchrl_pc.agents.networks import ActorNet, CriticNet, ExportedPolicy
from torchrl_pc.envs import ProcessControlEnv
from torchrl_pc.plants import LTIPlant, paper_machine

from conftest import exploration_samples

F32 = torch.float32

# ----------------------------------------------------------------------------- config
EDGES = [  # (field, accepted at the edge, rejected just past it, extra kwargs)
    ("actor_hidden", [1], [0], {}),
    ("critic_hidden", [1], [], {"critic_action_layer": 0}),
    ("critic_action_layer", 1, 2, {}),
    ("critic_action_layer", 0, -1, {}),
    ("action_mode", "clip", "squash", {}),
    ("invert_margin", 0.0, -1e-9, {}),
    ("init_scale", 1e-9, 0.0, {}),
    ("max_move", 1.0, 1.0 + 1e-9, {}),
    ("max_move", 1e-9, 0.0, {}),
    ("exploration", "gaussian", "normal", {}),
    ("ou_theta", 1e-9, 0.0, {}),
    ("sigma_init", 0.0, -1e-9, {"sigma_end": 0.0}),
    ("sigma_end", 0.1, 0.1 + 1e-9, {"sigma_init": 0.1}),
    ("sigma_end", 0.0, -1e-9, {}),
    ("sigma_anneal_frames", 1, 0, {}),
]


@pytest.mark.parametrize(("field", "ok", "bad", "extra"), EDGES)
def test_agent_config_ranges_at_their_edges(field, ok, bad, extra):
    AgentConfig(**{field: ok, **extra})
    with pytest.raises(ValueError, match=rf"agent\.{field}="):
        AgentConfig(**{field: bad, **extra})


# ----------------------------------------------------------------------------- builders
def _plant(low=-2.0, high=6.0):
    """A first-order plant whose input range [-2, 6] does not start at 0."""
    return LTIPlant(
        [[0.8]], [[0.5]], [[1.0]], [[0.0]], dt=1.0, u_bounds=(low, high), y_bounds=(-4.0, 12.0)
    )


def _linears(seq):
    return [m for m in seq if isinstance(m, torch.nn.Linear)]


def test_make_agent_builds_what_the_config_says():
    env = ProcessControlEnv(_plant(), batch_size=[3], seed=0)
    cfg = AgentConfig(
        actor_hidden=[7, 5],
        critic_hidden=[6, 4],
        actor_batch_norm=True,
        critic_batch_norm=False,
        critic_action_layer=1,
        action_mode="tanh",
        init_scale=0.5,
    )
    agent = make_agent(env, cfg)
    a, c = agent.actor_net, agent.critic_net
    assert [m.out_features for m in _linears(a.body)] == [7, 5]
    assert any(isinstance(m, torch.nn.BatchNorm1d) for m in a.body)
    assert not any(isinstance(m, torch.nn.BatchNorm1d) for m in c.modules())
    assert [m.out_features for m in _linears(c.pre)] == [6] and c.action_layer == 1
    assert a.action_mode == "tanh" and a.invert is None
    w = a.head.weight
    assert w.abs().max() <= 0.5 and w.min() < 0 < w.max()  # U[-0.5, 0.5], both signs
    td = env.reset()
    out = agent.critic(agent.actor(td))
    assert out["state_action_value"].shape == (3, 1)
    bn = make_agent(env, AgentConfig(critic_batch_norm=True, critic_action_layer=1))
    assert any(isinstance(m, torch.nn.BatchNorm1d) for m in bn.critic_net.pre)


def _actor(mode, **kw):
    low, high = torch.tensor([-2.0]), torch.tensor([6.0])
    net = ActorNet(
        torch.tensor([1.0, 3.0]), torch.tensor([2.0, 4.0]), low, high, hidden=[4], action_mode=mode
    )
    for p in net.parameters():
        torch.nn.init.zeros_(p)
    return net


@pytest.mark.parametrize(
    ("mode", "z", "u"),
    [
        ("none", 0.0, 2.0),  # the center of [-2, 6]
        ("none", 1.0, 6.0),  # center + half
        ("tanh", 50.0, 6.0),
        ("tanh", 0.5, 2.0 + 4.0 * 0.46211715726000974),  # inside: tanh(0.5), not 0.5
        ("tanh", -50.0, -2.0),
        ("clip", 3.0, 6.0),
        ("clip", -3.0, -2.0),
        ("invert", -1.0, -2.0),
    ],
)
def test_actor_and_exported_policy_map_the_head_to_engineering_units(mode, z, u):
    net = _actor(mode)
    net.head.bias.data.fill_(z)
    obs = torch.tensor([[0.5, 9.0]])
    assert net(obs).item() == pytest.approx(u)
    exported = ExportedPolicy(net)
    assert exported(obs).item() == pytest.approx(u)


def test_actor_normalises_the_observation_by_loc_and_scale():
    net = _actor("none")
    net.body[0].weight.data = torch.tensor([[1.0, 0.0], [0.0, 1.0], [0, 0], [0, 0]])
    net.head.weight.data = torch.tensor([[1.0, 10.0, 0.0, 0.0]])  # relu keeps positives
    obs = torch.tensor([[5.0, 11.0]])  # normalised: (5 - 1) / 2 = 2, (11 - 3) / 4 = 2
    assert net(obs).item() == pytest.approx(2.0 + 4.0 * (2.0 + 10.0 * 2.0))
    assert net.normalize.loc.dtype == F32 and net.u_low.dtype == F32
    net64 = ActorNet(
        torch.zeros(2, dtype=torch.float64),
        torch.ones(2, dtype=torch.float64),
        torch.tensor([-2.0], dtype=torch.float64),
        torch.tensor([6.0], dtype=torch.float64),
        hidden=[4],
    )
    assert {b.dtype for b in net64.buffers()} == {F32}


def test_critic_normalises_the_action_to_minus_one_one():
    c = CriticNet(
        torch.zeros(2),
        torch.ones(2),
        torch.tensor([-2.0]),
        torch.tensor([6.0]),
        hidden=[4],
        action_layer=0,
    )
    assert c.normalize_act(torch.tensor([[-2.0], [2.0], [6.0]])).flatten().tolist() == [-1, 0, 1]
    with pytest.raises(ValueError, match="action_layer must be in"):
        CriticNet(
            torch.zeros(2), torch.ones(2), torch.zeros(1), torch.ones(1), hidden=[4], action_layer=1
        )
    CriticNet(
        torch.zeros(2), torch.ones(2), torch.zeros(1), torch.ones(1), hidden=[4, 3], action_layer=1
    )


def test_network_defaults_and_their_errors():
    obs = (torch.zeros(2), torch.ones(2))
    bounds = (torch.tensor([-2.0]), torch.tensor([6.0]))
    a = ActorNet(*obs, *bounds, hidden=[4])
    assert a.invert.margin == 0.0 and a.head.weight.abs().max() <= 3e-3
    assert "margin=0.0" in repr(a.invert)
    flat = ActorNet(*obs, *bounds, hidden=[])  # no hidden layer: a linear policy
    assert flat(torch.zeros(3, 2)).shape == (3, 1) and flat.head.in_features == 2
    c = CriticNet(*obs, *bounds, hidden=[4, 3])  # the action joins at layer 1 by default
    assert [m.out_features for m in _linears(c.pre)] == [4]
    assert not any(isinstance(m, torch.nn.BatchNorm1d) for m in c.modules())
    assert c.head.weight.abs().max() <= 3e-3
    with pytest.raises(ValueError, match=r"^the critic needs at least one hidden layer"):
        CriticNet(*obs, *bounds, hidden=[])
    with pytest.raises(ValueError, match=r"^action_layer must be in \[0, 0\], got 1"):
        CriticNet(*obs, *bounds, hidden=[4], action_layer=1)
    with pytest.raises(ValueError, match=r"^unknown action_mode 'squash'"):
        ActorNet(*obs, *bounds, action_mode="squash")


def test_velocity_actor_validates_its_index_and_move():
    kw = dict(hidden=[4], max_move=0.5)
    args = (torch.zeros(3), torch.ones(3), torch.tensor([-2.0]), torch.tensor([6.0]))
    ActorNet(*args, u_prev_index=0, **kw)
    ActorNet(*args, u_prev_index=2, **kw)  # obs_dim 3, n_u 1: the last entry
    for bad in (None, -1, 3):
        with pytest.raises(ValueError, match=r"^max_move needs u_prev_index.*\(0 \.\. 2\), got"):
            ActorNet(*args, u_prev_index=bad, **kw)
    ActorNet(*args, u_prev_index=2, hidden=[4], max_move=1.0)
    for bad in (0.0, 1.0 + 1e-9, float("nan")):
        with pytest.raises(ValueError, match=r"^max_move must be in \(0, 1\]"):
            ActorNet(*args, u_prev_index=2, hidden=[4], max_move=bad)
    net = ActorNet(*args, u_prev_index=2, hidden=[4], max_move=0.25)
    assert net.u_move.item() == pytest.approx(0.25 * 8.0)


# ----------------------------------------------------------------------------- eq (5)
def test_inverted_gradients_on_bounds_that_do_not_start_at_zero():
    low, high = torch.tensor([-2.0]), torch.tensor([6.0])
    p = torch.tensor([[3.0], [3.0]], requires_grad=True)
    g = torch.tensor([[-1.0], [1.0]])  # dL/dp < 0: Q wants p up; > 0: down
    invert_gradients(p, low, high).backward(g)
    assert p.grad.flatten().tolist() == pytest.approx([-(6 - 3) / 8, (3 + 2) / 8])
    hook = InvertGradients(low, high, margin=0.25)  # pad 0.25 * 8 = 2 each side
    assert (hook.low.item(), hook.high.item()) == (-4.0, 8.0)
    with pytest.raises(ValueError, match="need low < high"):
        InvertGradients(torch.tensor([1.0]), torch.tensor([1.0]))
    with pytest.raises(ValueError, match="margin must be >= 0"):
        InvertGradients(low, high, margin=-0.1)


# ----------------------------------------------------------------------------- exploration
def _noise(kind, sigma=0.1, n=4096, steps=40, center=2.0):
    env = ProcessControlEnv(_plant(), batch_size=[n], seed=0)
    agent = make_agent(env, AgentConfig(exploration=kind, sigma_init=sigma, sigma_end=sigma))
    agent.actor_net.eval()
    for p in agent.actor_net.parameters():  # the actor sits at ``center`` exactly
        torch.nn.init.zeros_(p)
    agent.actor_net.head.bias.data.fill_((center - 2.0) / 4.0)
    td = env.reset()
    return exploration_samples(agent, td, center, steps)[..., 0]  # [steps, n]


def test_exploration_scale_before_any_schedule_is_sigma_times_the_range():
    noise = _noise("gaussian")  # range 8: sigma 0.1 is 0.8 input units
    assert noise.std().item() == pytest.approx(0.8, rel=0.05)


def test_ou_noise_has_the_configured_mean_reversion_per_sample():
    noise = _noise("ou", steps=60)
    x, y = noise[20:-1].flatten(), noise[21:].flatten()
    slope = (x * y).sum() / (x * x).sum()  # n_{t+1} = (1 - theta dt) n_t + ...
    assert slope.item() == pytest.approx(1 - 0.15, abs=0.01)


@pytest.mark.parametrize("kind", ["ou", "gaussian"])
def test_exploration_stays_inside_the_bounds(kind):
    noise = _noise(kind, sigma=0.5, n=512, steps=10, center=5.9)
    assert (noise + 5.9 <= 6.0 + 1e-6).all() and (noise + 5.9 >= -2.0 - 1e-6).all()
    assert (noise + 5.9 >= 6.0 - 1e-6).any()  # the bound is reached, not avoided


def test_noise_schedule_multiplier_cap_and_zero_sigma():
    env = ProcessControlEnv(_plant(), batch_size=[2], seed=0)
    for kind, attr in (("ou", "eps"), ("gaussian", "sigma")):
        cfg = AgentConfig(exploration=kind, sigma_init=0.2, sigma_end=0.1, sigma_anneal_frames=100)
        agent = make_agent(env, cfg)
        sched = NoiseSchedule(agent.noise, cfg)
        assert sched.attr == attr and getattr(agent.noise, attr).item() == pytest.approx(1.0)
        assert sched.update(50) == pytest.approx(0.15)
        assert getattr(agent.noise, attr).item() == pytest.approx(0.75)
        sched.limit(0.12)
        assert sched.sigma_at(0) == pytest.approx(0.12) and sched.sigma_at(100) == 0.1
        sched.limit(None)
        assert sched.sigma_at(0) == pytest.approx(0.2)
    cfg = AgentConfig(sigma_init=0.0, sigma_end=0.0)
    zero = NoiseSchedule(make_agent(env, cfg).noise, cfg)
    assert zero.update(0) == 0.0 and zero.noise.eps.item() == 0.0


# ----------------------------------------------------------------------------- loss, update
def test_loss_and_target_updater_ranges():
    env = ProcessControlEnv(paper_machine(), batch_size=[2], seed=0)
    agent = make_agent(env)
    for gamma in (0.0, 1.0):
        make_loss(agent, gamma=gamma, loss_function="l2", implementation="direct")
    for gamma in (-1e-9, 1.0 + 1e-9):
        with pytest.raises(ValueError, match="gamma must be in"):
            make_loss(agent, gamma=gamma, loss_function="l2", implementation="direct")
    loss = make_loss(agent, gamma=0.99, loss_function="l2", implementation="direct")
    make_target_updater(loss, kind="soft", tau=1.0, hard_every=1, implementation="direct")
    make_target_updater(loss, kind="hard", tau=0.5, hard_every=1, implementation="direct")
    for kw, msg in (
        ({"kind": "soft", "tau": 0.0}, r"loss\.tau=0\.0: must be in \(0\.0, 1\.0\]"),
        ({"kind": "soft", "tau": 1.0 + 1e-9}, r"loss\.tau=1\.000000001: must be in"),
        ({"kind": "hard", "hard_every": 0}, r"loss\.hard_every=0: must be an integer >= 1"),
        ({"kind": "polyak"}, r"loss\.target_update='polyak': choose one of"),
    ):
        with pytest.raises(ValueError, match=msg):
            make_target_updater(
                loss, **{"tau": 0.5, "hard_every": 1, "implementation": "direct", **kw}
            )


def _batch(env, agent, n=32):
    with torch.no_grad():
        td = env.rollout(2, agent.policy, break_when_any_done=False).reshape(-1)
    return td[:n]


def test_loss_function_reaches_the_critic_loss():
    env = ProcessControlEnv(paper_machine(), batch_size=[16], seed=0)
    agent = make_agent(env)
    batch = _batch(env, agent)
    l1 = make_loss(agent, gamma=0.9, loss_function="l1", implementation="direct")(batch.clone())[
        "loss_value"
    ]
    l2 = make_loss(agent, gamma=0.9, loss_function="l2", implementation="direct")(batch.clone())[
        "loss_value"
    ]
    assert l1.item() != pytest.approx(l2.item())


def test_one_update_moves_the_actor_up_the_critic_and_clips_each_network():
    torch.manual_seed(0)
    env = ProcessControlEnv(paper_machine(), batch_size=[16], seed=0)
    agent = make_agent(env, AgentConfig(action_mode="none"))
    loss = make_loss(agent, gamma=0.9, loss_function="l2", implementation="direct")
    batch = _batch(env, agent)
    opt_a = torch.optim.SGD(agent.actor_net.parameters(), lr=1e-3)
    opt_c = torch.optim.SGD(agent.critic_net.parameters(), lr=0.0)  # the critic stays put

    def q_of_actor():
        with torch.no_grad():
            td = agent.critic(agent.actor(batch.clone()))
        return td["state_action_value"].mean().item()

    before = q_of_actor()
    ddpg_update(loss, batch.clone(), opt_actor=opt_a, opt_critic=opt_c, grad_clip=None)
    assert q_of_actor() > before  # the actor ascended Q
    ddpg_update(loss, batch.clone(), opt_actor=opt_a, opt_critic=opt_c, grad_clip=1e-8)
    for net in (agent.actor_net, agent.critic_net):
        norm = torch.linalg.vector_norm(
            torch.stack([p.grad.norm() for p in net.parameters() if p.grad is not None])
        )
        assert norm.item() <= 1e-8 * (1 + 1e-4)


# ----------------------------------------------------------------------------- trim
def test_trim_settings_carry_gain_window_and_the_box():
    from types import SimpleNamespace

    from torchrl_pc.agents.integral_trim import trim_settings

    box = SimpleNamespace(low=torch.tensor([-1.0]), high=torch.tensor([4.0]))
    # a summary from before the hold has none: the window rule
    assert trim_settings({"gain": 0.3, "window": 0.2}) == {
        "gain": 0.3,
        "window": 0.2,
        "hold": None,
    }
    out = trim_settings({"gain": 0.3, "window": 0.2, "hold": 12}, box)
    assert set(out) == {"gain", "window", "hold", "y_low", "y_high"} and out["hold"] == 12
    assert (out["y_low"].item(), out["y_high"].item()) == (-1.0, 4.0)


def _echo_trim(**kw):
    """A trim around a policy that returns the setpoint it is fed: the trim's output."""
    from torchrl_pc.agents.integral_trim import IntegralTrim

    layout = {"y": slice(0, 1), "y_set": slice(1, 2)}
    return IntegralTrim(lambda obs: obs[:, 1:2].clone(), layout, **kw)


def test_trim_integrates_inside_the_window_inclusive_and_clamps_each_side():
    obs = lambda y, ys: torch.tensor([[y, ys]], dtype=torch.float64)  # noqa: E731
    t = _echo_trim(gain=0.5, window=0.25)
    assert t(obs(0.75, 1.0)).item() == 1.0  # fed y_set + z, z = 0 at the start
    assert t(obs(0.75, 1.0)).item() == 1.125  # e = 0.25, exactly the window: integrated
    assert t(obs(0.5, 1.0)).item() == 1.25  # e = 0.5: outside, z holds at 0.25
    d = _echo_trim(gain=0.5)  # the default window is 0.1
    d(obs(0.8, 1.0))
    assert d(obs(0.8, 1.0)).item() == 1.0  # e = 0.2: outside
    hi = _echo_trim(gain=1.0, window=5.0, y_high=torch.tensor([1.2]))
    hi(obs(0.0, 1.0))
    assert hi(obs(0.0, 1.0)).item() == pytest.approx(1.2)  # 1 + 1 clamped above
    lo = _echo_trim(gain=1.0, window=5.0, y_low=torch.tensor([0.5]))
    lo(obs(2.0, 1.0))
    assert lo(obs(2.0, 1.0)).item() == pytest.approx(0.5)  # 1 - 1 clamped below
    both = _echo_trim(gain=1.0, window=5.0, y_low=torch.tensor([0.5]), y_high=torch.tensor([1.2]))
    both(obs(0.0, 1.0))
    assert both(obs(0.0, 1.0)).item() == pytest.approx(1.2)
