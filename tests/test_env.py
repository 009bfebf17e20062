import pytest
import torch
from tensordict import TensorDict
from torchrl.envs.utils import check_env_specs

from torchrl_pc.envs import ProcessControlEnv, SetpointSchedule, compute_reward
from torchrl_pc.plants import distillation_column, paper_machine


def _step(env, td, u):
    td = td.clone()
    td.set("action", torch.as_tensor(u, dtype=torch.float32).reshape(env.n_envs, -1))
    return env.step(td)["next"]


@pytest.mark.parametrize(
    "kwargs",
    [
        {},
        {"include_error": True, "history_y": 3, "history_u": 2},
        {"output_noise_var": 0.1, "input_noise_var": 0.1},
    ],
)
def test_check_env_specs_siso(kwargs):
    check_env_specs(ProcessControlEnv(paper_machine(), batch_size=[5], seed=0, **kwargs))


def test_check_env_specs_mimo():
    env = ProcessControlEnv(
        distillation_column(),
        batch_size=[4],
        seed=0,
        history_y=1,
        history_u=1,
        output_noise_var=0.01,
    )
    check_env_specs(env)
    assert env.action_spec.shape == (4, 2)


def test_batched_equals_single_envs():
    n, steps = 6, 30
    y0 = torch.linspace(0, 10, n, dtype=torch.float64).unsqueeze(-1)
    ys = torch.arange(n, dtype=torch.float64).unsqueeze(-1)
    u = torch.rand(steps, n, 1) * 120 - 10  # some outside the bounds
    batched = ProcessControlEnv(paper_machine(), batch_size=[n], settle_steps=0)
    td = batched.reset_to(y0, ys)
    outs_b = []
    for t in range(steps):
        td = _step(batched, td, u[t])
        outs_b.append(td["y"])
    for i in range(n):
        single = ProcessControlEnv(paper_machine(), batch_size=[1], settle_steps=0)
        tds = single.reset_to(y0[i : i + 1], ys[i : i + 1])
        for t in range(steps):
            tds = _step(single, tds, u[t, i])
            assert torch.equal(tds["y"][0], outs_b[t][i])


def test_step_follows_plant_and_clips():
    env = ProcessControlEnv(paper_machine(), batch_size=[3], settle_steps=0)
    td = env.reset_to(torch.tensor([[2.0], [2.0], [2.0]]), torch.tensor([[5.0], [5.0], [5.0]]))
    nxt = _step(env, td, [50.0, 150.0, -20.0])
    assert nxt["y"].flatten().tolist() == pytest.approx([0.6 * 2 + 0.05 * 50, 0.6 * 2 + 5.0, 1.2])
    assert nxt["clipped"].flatten().tolist() == [False, True, True]
    assert nxt["u"].flatten().tolist() == [50.0, 100.0, 0.0]
    obs = nxt["observation"]
    assert obs.dtype == torch.float32 and obs.shape == (3, 2)
    assert obs[:, 1].tolist() == [5.0, 5.0, 5.0]


def test_reward_paper_eq1_and_l1_and_polar():
    e = torch.tensor([[0.01, -0.02], [0.5, 0.0], [0.0, -0.3]])
    r = compute_reward("paper", e, e, c=3.0, epsilon=0.05)
    assert r.flatten().tolist() == pytest.approx([3.0, -0.5, -0.3])
    assert compute_reward("l1", e, e, c=3.0, epsilon=0.05).flatten().tolist() == pytest.approx(
        [-0.03, -0.5, -0.3]
    )
    prev = torch.tensor([[1.0, 1.0], [1.0, 1.0], [0.0, 0.0]])
    assert compute_reward("polar", e, prev, c=3.0, epsilon=0.05).flatten().tolist() == [
        3.0,
        0.0,
        -1.0,
    ]
    with pytest.raises(ValueError, match="unknown reward"):
        compute_reward("quadratic", e, e, c=1.0, epsilon=0.1)


def test_reward_precision_slopes_the_band_and_leaves_the_outside():
    e = torch.tensor([[0.0, 0.0], [0.01, -0.03], [0.05, 0.05], [0.5, 0.0]])
    r = compute_reward("paper", e, e, c=4.0, epsilon=0.05, precision=0.5).flatten().tolist()
    # in band: c (1 - p mean|e| / eps) = 4 (1 - 0.5 * 0.02 / 0.05) = 3.2; at the edge c (1 - p)
    assert r == pytest.approx([4.0, 3.2, 2.0, -0.5])
    assert compute_reward("paper", e, e, c=4.0, epsilon=0.05, precision=0.0).tolist() == (
        compute_reward("paper", e, e, c=4.0, epsilon=0.05).tolist()
    )


def test_reward_units_box_scales_the_error_to_a_10_wide_box():
    def rewards(units, y_bounds, u):
        env = ProcessControlEnv(paper_machine(), batch_size=[3], settle_steps=0, epsilon=0.05,
                                reward_units=units, y_bounds=y_bounds)  # fmt: skip
        td = env.reset_to(torch.tensor([[5.0], [5.0], [2.0]]), torch.tensor([[5.0]] * 3))
        return _step(env, td, u)["reward"].flatten().tolist()

    # y = 0.6 y0 + 0.05 u: errors 0, 0.08 and -1.3 against the setpoint 5
    u = [40.0, 41.6, 50.0]
    assert rewards("output", (0.0, 20.0), u) == pytest.approx([5.0, -0.08, -1.3])
    # a 20-wide box halves every error: 0.04 is inside the band of 0.05, -1.3 costs 0.65
    assert rewards("box", (0.0, 20.0), u) == pytest.approx([5.0, 5.0, -0.65])
    # on a 10-wide box the units agree exactly (the paper's eq (1))
    assert rewards("box", (0.0, 10.0), u) == rewards("output", (0.0, 10.0), u)
    with pytest.raises(ValueError, match=r"env.reward_units='tenths'.*'box', 'output'"):
        ProcessControlEnv(paper_machine(), reward_units="tenths")


def test_termination_after_settle_steps_and_truncation():
    env = ProcessControlEnv(
        paper_machine(), batch_size=[2], settle_steps=3, max_steps=10, epsilon=0.05, reward_c=7.0
    )
    # env 0 sits at its setpoint (u = 40 holds y = 5); env 1 never reaches its setpoint.
    td = env.reset_to(torch.tensor([[5.0], [0.0]]), torch.tensor([[5.0], [10.0]]))
    flags = []
    for _ in range(3):
        td = _step(env, td, [40.0, 0.0])
        flags.append((td["terminated"].flatten().tolist(), td["reward"].flatten().tolist()))
    assert [f[0] for f in flags] == [[False, False], [False, False], [True, False]]
    assert flags[0][1] == [7.0, -10.0]
    env2 = ProcessControlEnv(paper_machine(), batch_size=[1], settle_steps=0, max_steps=4)
    td = env2.reset_to(torch.tensor([[5.0]]), torch.tensor([[5.0]]))
    truncs = []
    for _ in range(4):
        td = _step(env2, td, [40.0])
        truncs.append(bool(td["truncated"]))
        assert not bool(td["terminated"])
    assert truncs == [False, False, False, True]
    assert bool(td["done"])


def test_partial_reset_touches_only_done_envs():
    env = ProcessControlEnv(paper_machine(), batch_size=[4], seed=3)
    td = env.reset()
    td = _step(env, td, [10.0, 20.0, 30.0, 40.0])
    before = td.clone()
    mask = torch.tensor([[False], [True], [False], [True]])
    td.set("_reset", mask)
    out = env.reset(td)
    for k in ("y", "y_set", "observation", "step_count"):
        assert torch.equal(out[k][[0, 2]], before[k][[0, 2]]), k
    assert out["step_count"][[1, 3]].flatten().tolist() == [0, 0]
    assert out["is_init"].flatten().tolist() == [False, True, False, True]
    # the internal state of untouched envs continues unchanged
    nxt = _step(env, out, [10.0, 20.0, 30.0, 40.0])
    y_prev = before["y"][[0, 2]]
    expected = 0.6 * y_prev + 0.05 * torch.tensor([[10.0], [30.0]], dtype=torch.float64)
    assert torch.allclose(nxt["y"][[0, 2]], expected)


def test_rollout_auto_resets_done_envs():
    env = ProcessControlEnv(paper_machine(), batch_size=[8], seed=0, max_steps=7)
    td = env.rollout(30, break_when_any_done=False)
    steps = td["step_count"]
    assert steps.max() <= 6 and (steps == 0).sum() >= 8 * 4


def test_initial_conditions_at_rest_within_bounds():
    env = ProcessControlEnv(paper_machine(), batch_size=[500], seed=1, settle_steps=0)
    td = env.reset()
    y0 = td["y"]
    assert (y0 >= 0).all() and (y0 <= 10).all()
    assert set(td["y_set"].flatten().tolist()) <= set(float(i) for i in range(11))
    # at rest: the input that holds y0 keeps it there
    nxt = _step(env, td, td["u"].float())
    assert torch.allclose(nxt["y"], y0, atol=1e-5)


def test_mimo_reachable_setpoints():
    p = distillation_column()
    env = ProcessControlEnv(
        p, batch_size=[300], seed=0, setpoints={"kind": "reachable", "max_spread": 0.5}
    )
    td = env.reset()
    ys = td["y_set"]
    assert ((ys >= 0) & (ys <= 5)).all()
    assert ((ys[:, 0] - ys[:, 1]).abs() <= 0.5 + 1e-12).all()
    u_ss = torch.linalg.solve(p.dc_gain, ys.T).T
    assert ((u_ss >= -1e-9) & (u_ss <= 50 + 1e-9)).all()
    assert (td["y"] >= 0).all() and (td["y"] <= 5).all()


@pytest.mark.parametrize("var, key", [(0.1, "output"), (0.3, "output"), (0.1, "input")])
def test_noise_statistics(var, key):
    n = 20000
    kw = {f"{key}_noise_var": var}
    env = ProcessControlEnv(paper_machine(), batch_size=[n], seed=0, settle_steps=0, **kw)
    td = env.reset_to(torch.full((n, 1), 5.0), torch.full((n, 1), 5.0))
    nxt = _step(env, td, torch.full((n,), 40.0))
    if key == "output":
        noise = nxt["y_measured"] - nxt["y"]
        assert torch.allclose(nxt["observation"][:, 0].double(), nxt["y_measured"][:, 0], atol=1e-5)
    else:
        noise = nxt["u"] - 40.0
    assert noise.mean().abs() < 4 * (var / n) ** 0.5
    assert noise.var().item() == pytest.approx(var, rel=0.05)


def test_seeding_determinism():
    def run(seed):
        env = ProcessControlEnv(
            paper_machine(), batch_size=[16], output_noise_var=0.1, input_noise_var=0.1
        )
        env.set_seed(seed)
        torch.manual_seed(seed)
        return env.rollout(40, break_when_any_done=False)

    a, b, c = run(5), run(5), run(6)
    for k in ("observation", ("next", "reward"), "y_set", ("next", "y")):
        assert torch.equal(a[k], b[k])
    assert not torch.equal(a["observation"], c["observation"])


def test_schedule_switches_at_given_steps():
    sched = SetpointSchedule([0, 5, 8], [[2.0], [6.0], [4.0]])
    env = ProcessControlEnv(paper_machine(), batch_size=[2], schedule=sched, settle_steps=0)
    td = env.reset()
    seen = [td["y_set"][0, 0].item()]
    for _ in range(10):
        td = _step(env, td, [40.0, 40.0])
        seen.append(td["y_set"][0, 0].item())
    assert seen == [2.0] * 5 + [6.0] * 3 + [4.0] * 3


def test_observation_layout_history():
    env = ProcessControlEnv(
        paper_machine(),
        batch_size=[1],
        include_error=True,
        history_y=2,
        history_u=2,
        settle_steps=0,
    )
    lay = env.observation_layout
    assert list(lay) == ["y", "y_set", "error", "y_history", "u_history"] and env.obs_dim == 7
    td = env.reset_to(torch.tensor([[2.0]]), torch.tensor([[5.0]]))
    o = td["observation"][0]
    assert o[lay["y_history"]].tolist() == [2.0, 2.0]
    assert o[lay["u_history"]].tolist() == [16.0, 16.0]  # the input at rest for y = 2: 2 / 0.125
    td = _step(env, td, [60.0])
    td = _step(env, td, [0.0])
    o = td["observation"][0]
    assert o[lay["u_history"]].tolist() == [0.0, 60.0]
    y1 = 0.6 * 2 + 0.05 * 60
    assert o[lay["y_history"]].tolist() == pytest.approx([y1, 2.0])
    assert o[lay["error"]].item() == pytest.approx(o[lay["y"]].item() - 5.0)
    assert env.observation_loc.shape == env.observation_scale.shape == (7,)


def test_history_holds_commanded_inputs_and_noisy_rest_samples():
    """The controller sees what it commanded (not the input noise) and, at reset, past
    samples of the rest output, each with its own measurement noise."""
    env = ProcessControlEnv(
        paper_machine(),
        batch_size=[2000],
        history_y=3,
        history_u=2,
        input_noise_var=0.1,
        output_noise_var=0.2,
        settle_steps=0,
        seed=0,
    )
    lay = env.observation_layout
    td = env.reset_to(torch.full((2000, 1), 4.0), torch.full((2000, 1), 5.0))
    hist = td["observation"][:, lay["y_history"]].double()
    assert hist.mean().item() == pytest.approx(4.0, abs=0.02)
    assert hist.var(0).tolist() == pytest.approx([0.2] * 3, rel=0.1)
    assert torch.corrcoef(hist.T)[0, 1].abs().item() < 0.1  # independent samples
    td = _step(env, td, torch.full((2000, 1), 70.0))
    u_hist = td["observation"][:, lay["u_history"]]
    assert (u_hist[:, 0] == 70.0).all() and (u_hist[:, 1] == 32.0).all()  # rest input 4 / 0.125
    assert td["u"].double().var().item() == pytest.approx(0.1, rel=0.15)  # the plant got noise


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"reward": "square"}, r"env.reward='square': choose one of \('paper'"),
        ({"u_bounds": (5.0, 1.0)}, "low < high"),
        ({"y_bounds": (0.0, 0.0)}, "low < high"),
        ({"setpoints": [1.0, 12.0]}, "outside the output bounds"),
        ({"batch_size": [2, 3]}, "batch_size"),
        ({"max_steps": 0}, "max_steps"),
        ({"output_noise_var": -1.0}, "output_noise_var"),
        ({"reward_on": "oracle"}, "reward_on"),
        ({"reward_precision": 1.5}, r"reward_precision=1.5: must be in \[0.0, 1.0\]"),
        ({"reward_precision": float("nan")}, "reward_precision=nan: must be in"),
        ({"reward": "l1", "reward_precision": 0.5}, "applies to env.reward=paper only"),
        ({"max_steps": 200.5}, "max_steps=200.5: must be an integer >= 1"),
        ({"trip": "sometimes"}, "trip='sometimes': must be null, auto or a number > 0"),
    ],
)
def test_bad_construction_raises(kwargs, match):
    kw = {"batch_size": [2], **kwargs}
    with pytest.raises(ValueError, match=match):
        ProcessControlEnv(paper_machine(), **kw)


def test_bad_actions_and_setpoints_raise():
    env = ProcessControlEnv(paper_machine(), batch_size=[2])
    td = env.reset()
    with pytest.raises(ValueError, match="shape"):
        env.step(td.clone().set("action", torch.zeros(2, 3)))
    with pytest.raises(ValueError, match="non-finite"):
        env.step(td.clone().set("action", torch.tensor([[1.0], [float("nan")]])))
    with pytest.raises(ValueError, match="non-finite"):
        env.step(td.clone().set("action", torch.tensor([[float("inf")], [1.0]])))
    with pytest.raises(ValueError, match="outside the output bounds"):
        env.reset_to(y_set=torch.tensor([[3.0], [11.0]]))
    with pytest.raises(ValueError, match="shape"):
        env.reset(TensorDict({"y_set0": torch.zeros(2, 2, dtype=torch.float64)}, batch_size=[2]))
    with pytest.raises(TypeError, match="LTIPlant"):
        ProcessControlEnv("paper_machine")


def test_reward_on_noise_free_output():
    kw = dict(batch_size=[4], settle_steps=0, output_noise_var=0.3, seed=0)
    noisy = ProcessControlEnv(paper_machine(), reward="l1", **kw)
    clean = ProcessControlEnv(paper_machine(), reward="l1", reward_on="noise_free", **kw)
    for env in (noisy, clean):
        td = env.reset_to(torch.full((4, 1), 5.0), torch.full((4, 1), 5.0))
        env._last = _step(env, td, [40.0] * 4)
    assert torch.allclose(clean._last["reward"], torch.zeros(4, 1), atol=1e-6)
    assert (noisy._last["reward"] < -1e-3).all()


def test_move_penalty_subtracts_the_input_move_in_fractions_of_its_range():
    """reward = eq (1) - penalty * |u[t] - u[t-1]| / (u_high - u_low), the first move from
    the input at rest (the paper machine: u_rest = y0 / 0.125, u in [0, 100])."""
    kw = dict(batch_size=[3], reward="l1", settle_steps=0, seed=0)
    plain = ProcessControlEnv(paper_machine(), **kw)
    damped = ProcessControlEnv(paper_machine(), move_penalty=2.0, **kw)
    y0, ys = torch.tensor([[0.0], [4.0], [8.0]]), torch.full((3, 1), 5.0)
    u1, u2 = [30.0, 32.0, 150.0], [10.0, 32.0, 90.0]  # 150 is clipped to 100
    moves = [
        torch.tensor([[30.0], [0.0], [36.0]]) / 100,  # from u_rest = 0, 32, 64
        torch.tensor([[20.0], [0.0], [10.0]]) / 100,
    ]
    td_p, td_d = plain.reset_to(y0, ys), damped.reset_to(y0, ys)
    for u, move in zip((u1, u2), moves, strict=True):
        nxt_p, nxt_d = _step(plain, td_p, u), _step(damped, td_d, u)
        assert torch.allclose(nxt_d["reward"], nxt_p["reward"] - 2.0 * move, atol=1e-5)
        assert torch.equal(nxt_d["y"], nxt_p["y"])  # the plant is not touched
        td_p, td_d = nxt_p, nxt_d


def test_an_unstable_plant_trips_its_interlock_instead_of_running_away():
    """Open-loop unstable: the output that leaves the box widened by one range ends the
    episode with the reward of staying at that error to the end; the tripped copy then holds
    still (finite however long an evaluation runs on) until its reset."""
    from torchrl_pc.plants import integrating, unstable

    p = unstable()  # y in [-5, 5]: trips outside [-15, 15]
    env = ProcessControlEnv(p, batch_size=[2], settle_steps=0, max_steps=400, seed=0)
    assert env.trip == 1.0 and ProcessControlEnv(integrating()).trip is None
    y0 = torch.tensor([[1.0], [0.0]], dtype=torch.float64)
    td = env.reset_to(y0, torch.zeros(2, 1, dtype=torch.float64))
    hold = torch.zeros(2, 1)  # copy 1's rest input; copy 0 rests at y = 1 on -0.92, loses it
    rewards, ys, tripped_at = [], [], None
    for t in range(300):
        td = env.step(td.empty().set("action", hold))["next"]
        rewards.append(td["reward"][:, 0]), ys.append(td["y"][:, 0])
        if tripped_at is None and td["terminated"][0, 0]:
            tripped_at = t
    y = torch.stack(ys)
    assert tripped_at is not None and y[tripped_at - 1, 0].abs() <= 15 < y[tripped_at, 0].abs()
    left = 400 - tripped_at
    assert float(rewards[tripped_at][0]) == pytest.approx(-float(y[tripped_at, 0].abs()) * left)
    assert (y[tripped_at:, 0] == y[tripped_at, 0]).all() and torch.isfinite(y).all()
    assert not td["terminated"][1, 0] and (y[:, 1] == 0).all()  # the copy at rest stays put
    td = env.reset_to(y0, torch.zeros(2, 1, dtype=torch.float64))
    assert not td["terminated"].any() and td["y"][0, 0] == 1.0
    with pytest.raises(ValueError, match=r"trip=0: must be in \(0.0, inf\]"):
        ProcessControlEnv(p, trip=0)


def test_step_plants_is_step_without_the_bookkeeping():
    """``step_plants`` (the evaluation's loop) gives the entries ``step`` puts under "next",
    from the same state and generator."""
    from torchrl_pc.plants import fopdt

    a = ProcessControlEnv(fopdt(), batch_size=[5], seed=3, output_noise_var=0.1)
    b = ProcessControlEnv(fopdt(), batch_size=[5], seed=3, output_noise_var=0.1)
    ta, tb = a.reset(), b.reset()
    for k in range(4):
        u = torch.full((5, 1), 2.0 + k)
        ta = a.step(ta.empty().set("action", u))["next"]
        tb = b.step_plants(u)
        for key in ("observation", "y", "y_measured", "y_set", "u", "reward", "terminated"):
            assert torch.equal(ta[key], tb[key]), key
