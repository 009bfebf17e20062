import pytest
import torch

from torchrl_pc.agents import ActorNet, InvertGradients, invert_gradients


def _grad_through(p_values, dq_dp, low, high):
    """dLoss/dp for loss = -sum(dq_dp * hook(p)), i.e. the actor loss with dQ/dp given."""
    p = torch.tensor(p_values, dtype=torch.float64, requires_grad=True)
    q = (
        torch.tensor(dq_dp, dtype=torch.float64)
        * invert_gradients(
            p, torch.tensor(low, dtype=torch.float64), torch.tensor(high, dtype=torch.float64)
        )
    ).sum()
    (-q).backward()
    return -p.grad  # the rescaled dQ/dp that reaches the actor


@pytest.mark.parametrize(
    "p, g, expected",
    [
        (25.0, 2.0, 2.0 * (100 - 25) / 100),  # inside, suggests increasing
        (25.0, -2.0, -2.0 * (25 - 0) / 100),  # inside, suggests decreasing
        (100.0, 3.0, 0.0),  # at the upper bound, pushing up: stopped
        (100.0, -3.0, -3.0 * 1.0),  # at the upper bound, pushing down: full step
        (0.0, -1.0, 0.0),  # at the lower bound, pushing down: stopped
        (0.0, 1.0, 1.0),  # at the lower bound, pushing up: full step
        (120.0, 1.0, 1.0 * (100 - 120) / 100),  # outside above, pushing up: inverted
        (120.0, -1.0, -1.0 * (120 - 0) / 100),  # outside above, pushing down: amplified
        (-10.0, -1.0, -1.0 * (-10 - 0) / 100),  # outside below, pushing down: inverted
    ],
)
def test_eq5_siso_hand_computed(p, g, expected):
    out = _grad_through([p], [g], [0.0], [100.0])
    assert out.item() == pytest.approx(expected, abs=1e-12)


def test_eq5_mimo_per_dimension():
    p = [[10.0, 45.0], [60.0, -5.0]]
    g = [[1.0, -2.0], [-0.5, 4.0]]
    out = _grad_through(p, g, [0.0, 0.0], [50.0, 50.0])
    expected = torch.tensor(
        [[1.0 * 40 / 50, -2.0 * 45 / 50], [-0.5 * 60 / 50, 4.0 * 55 / 50]], dtype=torch.float64
    )
    assert torch.allclose(out, expected, atol=1e-12)


def test_forward_is_identity_and_margin_widens_bounds():
    hook = InvertGradients(torch.tensor([0.0]), torch.tensor([100.0]), margin=0.1)
    assert hook.low.item() == pytest.approx(-10.0) and hook.high.item() == pytest.approx(110.0)
    p = torch.tensor([[100.0]], requires_grad=True)
    out = hook(p)
    assert torch.equal(out, p.detach())
    (-3.0 * out).sum().backward()  # dQ/dp = 3, at the hard bound
    assert -p.grad.item() == pytest.approx(3.0 * (110 - 100) / 120)
    with pytest.raises(ValueError, match="margin"):
        InvertGradients(torch.zeros(1), torch.ones(1), margin=-0.1)


def test_actor_modes_keep_bounds_as_documented():
    obs = torch.randn(256, 2) * 50
    low, high = torch.zeros(1), torch.full((1,), 100.0)
    for mode in ("tanh", "clip"):
        net = ActorNet(
            torch.zeros(2), torch.ones(2), low, high, hidden=[16], action_mode=mode, init_scale=3.0
        )
        a = net(obs)
        assert (a >= 0).all() and (a <= 100).all(), mode
    net = ActorNet(torch.zeros(2), torch.ones(2), low, high, hidden=[16], action_mode="invert")
    a = net(obs)
    assert a.grad_fn is not None and "InvertGradients" in type(a.grad_fn).__name__
    with pytest.raises(ValueError, match="action_mode"):
        ActorNet(torch.zeros(2), torch.ones(2), low, high, action_mode="sigmoid")
