"""Property-based tests of the environment over random stable LTI plants (hypothesis):
SISO and MIMO, 1-4 states, random bounds and batch sizes."""

import control
import numpy as np
import torch
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from tensordict import TensorDict

from torchrl_pc.envs import ProcessControlEnv
from torchrl_pc.plants import LTIPlant

SETTINGS = settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@st.composite
def plants(draw):
    """A random stable plant with an input box and an output box holding what it reaches."""
    n_x = draw(st.integers(1, 4))
    n_u = draw(st.integers(1, 2))
    n_y = draw(st.sampled_from([1, n_u]))  # square MIMO (reachable setpoints need G(1)^-1)
    seed = draw(st.integers(0, 2**31 - 1))
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(n_x, n_x))
    rho = max(abs(np.linalg.eigvals(A)))
    A = A / rho * draw(st.floats(0.1, 0.95))
    B = rng.normal(size=(n_x, n_u))
    C = rng.normal(size=(n_y, n_x))
    G = C @ np.linalg.solve(np.eye(n_x) - A, B)
    if np.linalg.matrix_rank(G) < min(n_u, n_y) or abs(np.linalg.svd(G)[1]).min() < 0.05:
        G = None
    u_high = draw(st.floats(1.0, 50.0))
    # Output box: every output the input box reaches at steady state, with a margin.
    corners = np.array(np.meshgrid(*[[0.0, u_high]] * n_u)).reshape(n_u, -1)
    gain = C @ np.linalg.solve(np.eye(n_x) - A, B)
    reach = gain @ corners
    lo, hi = reach.min(1) - 1.0, reach.max(1) + 1.0
    plant = LTIPlant(
        A,
        B,
        C,
        dt=1.0,
        u_bounds=([0.0] * n_u, [u_high] * n_u),
        y_bounds=(lo.tolist(), hi.tolist()),
    )
    return plant, G is not None


def _env(plant, n, **kw):
    # "range" setpoints and initial outputs: inside the box, whatever the plant's gain.
    return ProcessControlEnv(
        plant, batch_size=[n], setpoints="range", initial_outputs="range", seed=0, **kw
    )


def _actions(env, steps, gen):
    lo, hi = env.u_box.low, env.u_box.high
    span = hi - lo
    u = lo + span * (torch.rand(steps, env.n_envs, env.plant.n_u, generator=gen) * 1.6 - 0.3)
    return u.float()


@SETTINGS
@given(plants(), st.integers(1, 16), st.integers(0, 1000))
def test_outputs_stay_finite_and_out_of_box_actions_are_clipped_and_flagged(p, n, seed):
    plant, _ = p
    env = _env(plant, n, max_steps=50)
    td = env.reset()
    gen = torch.Generator().manual_seed(seed)
    for u in _actions(env, 30, gen):
        td["action"] = u
        out = env.step(td)["next"]
        assert torch.isfinite(out["y"]).all() and torch.isfinite(out["observation"]).all()
        outside = ((u < env.u_box.low.float()) | (u > env.u_box.high.float())).any(-1)
        assert torch.equal(out["clipped"].squeeze(-1), outside)
        applied = out["u"]
        assert (applied >= env.u_box.low - 1e-9).all() and (applied <= env.u_box.high + 1e-9).all()
        td = out.clone()


@SETTINGS
@given(plants(), st.integers(2, 12), st.data())
def test_partial_reset_changes_only_the_reset_plants(p, n, data):
    plant, _ = p
    env = _env(plant, n)
    td = env.reset()
    td["action"] = env.action_spec.rand()
    td = env.step(td)["next"]
    before = env.state_tensors()
    mask = torch.tensor(data.draw(st.lists(st.booleans(), min_size=n, max_size=n)))
    reset = env.reset(TensorDict({"_reset": mask.unsqueeze(-1)}, batch_size=[n]))
    after = env.state_tensors()
    for k in ("x", "y", "u", "y_set"):
        assert torch.equal(before[k][~mask], after[k][~mask]), k
    assert torch.equal(reset["is_init"].squeeze(-1), mask)
    assert (after["t"][mask] == 0).all()


@SETTINGS
@given(plants(), st.integers(2, 8), st.integers(0, 1000))
def test_batched_equals_n_unbatched(p, n, seed):
    plant, _ = p
    batched = _env(plant, n)
    gen = torch.Generator().manual_seed(seed)
    box = batched.y_box
    y0 = box.low + box.range * torch.rand(n, plant.n_y, generator=gen, dtype=torch.float64)
    ys = box.low + box.range * torch.rand(n, plant.n_y, generator=gen, dtype=torch.float64)
    us = _actions(batched, 20, gen)
    td = batched.reset_to(y0, ys)
    ys_b = []
    for u in us:
        td["action"] = u
        td = batched.step(td)["next"].clone()
        ys_b.append(td["y"])
    for i in range(n):
        single = _env(plant, 1)
        tdi = single.reset_to(y0[i : i + 1], ys[i : i + 1])
        for t, u in enumerate(us):
            tdi["action"] = u[i : i + 1]
            tdi = single.step(tdi)["next"].clone()
            assert torch.allclose(tdi["y"][0], ys_b[t][i], atol=1e-10, rtol=1e-10)


@SETTINGS
@given(plants(), st.integers(0, 1000))
def test_discrete_plant_matches_python_control(p, seed):
    plant, _ = p
    env = _env(plant, 1, max_steps=100)
    gen = torch.Generator().manual_seed(seed)
    low, span = env.u_box.low, env.u_box.range
    u = (low + span * torch.rand(40, plant.n_u, generator=gen, dtype=torch.float64)).float()
    y0 = torch.zeros(1, plant.n_y, dtype=torch.float64)
    if not env.y_box.contains(y0).all():
        y0 = (env.y_box.low + env.y_box.high).unsqueeze(0) / 2
    td = env.reset_to(y0, env.y_box.center.unsqueeze(0))
    x0 = env.state_tensors()["x"][0].numpy()
    ys = []
    for k in range(40):
        td["action"] = u[k : k + 1]
        td = env.step(td)["next"].clone()
        ys.append(td["y"][0].numpy())
    sys = control.ss(plant.A.numpy(), plant.B.numpy(), plant.C.numpy(), plant.D.numpy(), dt=1.0)
    # The env reports y_(k+1) after applying u_k: python-control's output one sample later.
    u_all = np.vstack([u.double().numpy(), u[-1:].double().numpy()]).T  # [n_u, 41]
    resp = control.forced_response(sys, T=np.arange(41.0), U=u_all, X0=x0)
    ref = np.atleast_2d(resp.outputs)[:, 1:].T
    assert np.allclose(np.array(ys), ref, atol=1e-8, rtol=1e-8)


@SETTINGS
@given(plants(), st.integers(1, 8), st.integers(0, 1000))
def test_reset_to_places_the_plant_at_rest_at_the_output(p, n, seed):
    plant, invertible = p
    assume(invertible)  # a plant with (almost) no gain cannot hold an output at rest
    env = _env(plant, n)
    gen = torch.Generator().manual_seed(seed)
    box = env.y_box
    y0 = box.low + box.range * torch.rand(n, plant.n_y, generator=gen, dtype=torch.float64)
    td = env.reset_to(y0, box.center.expand(n, -1))
    assert torch.allclose(td["y"], y0, atol=1e-8)
    s = env.state_tensors()
    x, u = s["x"], s["u"]
    x_next = x @ plant.A.T + u @ plant.B.T
    assert torch.allclose(x_next, x, atol=1e-8), "not at rest: the state moves under u_rest"
