"""Tests aimed at the bugs a review planted and no test caught (issue "Trustworthy
numbers"): each fails if its rule is broken, against hand-built trajectories."""

import pytest
import torch

from torchrl_pc.agents import AgentConfig, make_agent
from torchrl_pc.envs import ProcessControlEnv
from torchrl_pc.envs.rewards import compute_reward
from torchrl_pc.evaluation import siso_criterion
from torchrl_pc.evaluation.metrics import episode_metrics, tracking_error
from torchrl_pc.plants import distillation_column, paper_machine

from conftest import exploration_samples

F64 = torch.float64


def _traj(e_of_t, steps=200, y_set=5.0):
    """A SISO trajectory whose tracking error at output time t is ``e_of_t(t)``."""
    ys = torch.full((1, steps + 1, 1), y_set, dtype=F64)
    y = ys.clone()
    for t in range(1, steps + 1):
        y[0, t, 0] = y_set + e_of_t(t)
    return {"y": y, "y_set": ys}


def test_criterion_final_error_rule_alone_fails_an_episode():
    crit = siso_criterion()  # band 0.1 from t = 20, mean |e| <= 0.02 over the last 100
    ok = _traj(lambda t: 0.0 if t >= 20 else 3.0)
    offset = _traj(lambda t: 0.05 if t >= 20 else 3.0)  # in the band, but a 0.05 offset
    assert crit.settled(ok).item() and not crit.settled(offset).item()


def test_criterion_band_start_alone_fails_an_episode():
    crit = siso_criterion()
    late = _traj(lambda t: 0.0 if t >= 21 else 3.0)  # out of the band at t = 20 only
    on_time = _traj(lambda t: 0.0 if t >= 20 else 3.0)
    assert crit.settled(on_time).item() and not crit.settled(late).item()
    spike = _traj(lambda t: 0.5 if t == 60 else (0.0 if t >= 20 else 3.0))
    assert not crit.settled(spike).item()  # the band holds at every t >= 20, not from 100


def test_tracking_error_is_against_the_setpoint_the_action_aimed_at():
    """A setpoint change at t = 3: the output at t = 3 answers the action taken at t = 2,
    which aimed at the old setpoint."""
    y = torch.tensor([[[0.0], [1.0], [1.0], [1.0], [2.0], [2.0]]], dtype=F64)
    y_set = torch.tensor([[[1.0], [1.0], [1.0], [2.0], [2.0], [2.0]]], dtype=F64)
    e = tracking_error(y, y_set)[0, :, 0].tolist()
    assert e == [-1.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    m = episode_metrics(
        y, y_set, torch.ones(1, 5, 1), u_low=torch.zeros(1), u_high=torch.ones(1) * 2
    )
    assert m["iae"].item() == 0.0 and m["overshoot"].item() == 0.0
    # against the current setpoint the same trajectory would show an error of 1 at t = 3
    assert (y[0, 3, 0] - y_set[0, 3, 0]).item() == -1.0


def test_time_at_bounds_counts_a_step_with_any_input_at_a_bound():
    y = torch.zeros(1, 5, 2, dtype=F64)
    u = torch.tensor([[[0.0, 5.0], [5.0, 5.0], [5.0, 10.0], [5.0, 5.0]]], dtype=F64)
    m = episode_metrics(
        y, y, u, u_low=torch.zeros(2, dtype=F64), u_high=torch.full((2,), 10.0, dtype=F64)
    )
    assert m["time_at_bounds"].item() == pytest.approx(0.5)  # steps 0 and 2 of 4


def test_reward_band_edges_single_and_multiple_outputs():
    eps = 0.01
    at_edge = torch.tensor([[eps], [eps + 1e-9], [-eps]], dtype=F64)
    r = compute_reward("paper", at_edge, at_edge, c=5.0, epsilon=eps).flatten().tolist()
    assert r[0] == 5.0 and r[1] == pytest.approx(-(eps + 1e-9)) and r[2] == 5.0
    two = torch.tensor([[eps, -eps], [eps, 0.02]], dtype=F64)
    r = compute_reward("paper", two, two, c=5.0, epsilon=eps).flatten().tolist()
    assert r == pytest.approx([5.0, -(eps + 0.02)])  # every output in the band, or the l1


def test_polar_reward_needs_every_output_closer():
    prev = torch.tensor([[1.0, 1.0], [1.0, 1.0], [0.005, 0.005]], dtype=F64)
    now = torch.tensor([[0.5, 0.5], [0.5, 1.5], [0.005, 0.005]], dtype=F64)
    r = compute_reward("polar", now, prev, c=5.0, epsilon=0.01).flatten().tolist()
    assert r == [0.0, -1.0, 5.0]


@pytest.mark.parametrize("kind", ["ou", "gaussian"])
def test_exploration_noise_scale_is_sigma_times_the_action_range(kind):
    """Measured noise standard deviation against the configured sigma (fraction of the
    range): the paper machine's input range is 100, so sigma 0.1 is 10 input units."""
    torch.manual_seed(0)
    env = ProcessControlEnv(paper_machine(), batch_size=[4096], seed=0)
    cfg = AgentConfig(exploration=kind, sigma_init=0.1, sigma_end=0.1)
    agent = make_agent(env, cfg)
    td = env.reset_to(torch.full((4096, 1), 5.0, dtype=F64), torch.full((4096, 1), 5.0, dtype=F64))
    agent.actor_net.eval()
    with torch.no_grad():
        mean = agent.actor(td.clone())["action"]
    # [30, N, 1]; clipping at u in [0, 100] is far away
    noise = exploration_samples(agent, td, mean, 30)
    if kind == "gaussian":
        assert noise.std().item() == pytest.approx(10.0, rel=0.05)
    else:
        # OU with theta 0.15, dt 1: stationary std sigma / sqrt(1 - (1 - theta)^2) ~ 1.9 sigma;
        # after 30 steps from 0 it is within a few per cent of that.
        assert noise[-1].std().item() == pytest.approx(10.0 / (1 - 0.85**2) ** 0.5, rel=0.1)


def test_invert_margin_reaches_the_inverted_gradient_hook():
    env = ProcessControlEnv(distillation_column(), batch_size=[2])
    for margin in (0.0, 0.25):
        net = make_agent(env, AgentConfig(invert_margin=margin)).actor_net
        hooks = [m for m in net.modules() if type(m).__name__ == "InvertGradients"]
        assert hooks, "the actor has its eq (5) hook"
        low, high = hooks[0].low, hooks[0].high
        assert torch.allclose(high - low, torch.full((2,), 50.0 * (1 + 2 * margin)))


def test_overshoot_is_against_the_setpoint_the_action_aimed_at():
    """At t = 3 the output 1.5 answers an action aimed at the old setpoint 1: 0.5 past it
    (in the step's direction), although it is below the new setpoint 2."""
    y = torch.tensor([[[0.0], [1.0], [1.0], [1.5], [2.0], [2.0]]], dtype=F64)
    y_set = torch.tensor([[[1.0], [1.0], [1.0], [2.0], [2.0], [2.0]]], dtype=F64)
    m = episode_metrics(
        y, y_set, torch.ones(1, 5, 1), u_low=torch.zeros(1), u_high=torch.ones(1) * 2
    )
    assert m["overshoot"].item() == pytest.approx(0.5)
