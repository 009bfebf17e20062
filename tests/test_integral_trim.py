import pytest
import torch

from torchrl_pc.agents import IntegralTrim
from torchrl_pc.evaluation import criterion_for
from torchrl_pc.evaluation.criterion import run_episodes
from torchrl_pc.plants import distillation_column


def _droop_policy(plant, weak_fraction=0.9):
    """Static feedforward ``u = G(1)^-1 y_set`` that delivers only ``weak_fraction`` of the
    weak output direction: the offset the learned column policies leave."""
    g = plant.dc_gain
    u_, _, _ = torch.linalg.svd(g)
    weak = u_[:, 1:2]
    shrink = torch.eye(2, dtype=torch.float64) - (1 - weak_fraction) * weak @ weak.T
    gain = torch.linalg.solve(g, shrink).T.float()  # y_set [E, 2] -> u [E, 2]

    def policy(obs):
        return obs[:, 2:4] @ gain

    return policy


def test_trim_removes_the_weak_direction_offset_on_the_column():
    plant = distillation_column()
    crit = criterion_for(plant)
    env = crit.make_env(plant)
    policy = _droop_policy(plant)
    args = dict(y0=crit.y0, y_set=crit.y_set, steps=crit.steps)
    bare = run_episodes(policy, env, **args)
    trim = IntegralTrim(
        policy,
        env.observation_layout,
        gain=0.2,
        window=0.1,
        y_low=env.y_box.low,
        y_high=env.y_box.high,
    )
    trimmed = run_episodes(trim, env, **args)
    e_bare = (bare["y"][:, -20:] - bare["y_set"][:, -20:]).abs().amax()
    e_trim = (trimmed["y"][:, -20:] - trimmed["y_set"][:, -20:]).abs().amax()
    assert e_bare > 0.01, e_bare  # the droop leaves a visible offset ...
    assert e_trim < 1e-4, e_trim  # ... which the trim drives to zero
    lo, hi = env.u_box.low, env.u_box.high
    assert ((trimmed["u"] >= lo) & (trimmed["u"] <= hi)).all()


def test_trim_integrates_only_inside_the_window_and_shifts_the_error_block():
    layout = {"y": slice(0, 1), "y_set": slice(1, 2), "error": slice(2, 3)}
    seen = []

    def policy(obs):
        seen.append(obs.clone())
        return torch.zeros(obs.shape[0], 1)

    trim = IntegralTrim(policy, layout, gain=0.5, window=0.1)
    trim.reset(1)
    obs = lambda y, ys: torch.tensor([[y, ys, y - ys]])  # noqa: E731
    trim(obs(0.0, 1.0))  # |e| = 1 > window: no integration
    trim(obs(0.95, 1.0))  # |e| = 0.05: z = 0.025
    trim(obs(0.95, 1.0))
    assert torch.allclose(seen[1][0], torch.tensor([0.95, 1.0, -0.05]))
    assert torch.allclose(seen[2][0], torch.tensor([0.95, 1.025, 0.95 - 1.025]))
    trim.reset(1)
    trim(obs(0.95, 1.0))
    assert torch.allclose(seen[3][0, 1], torch.tensor(1.0))  # reset zeroes the trim


def test_trim_keeps_the_shifted_setpoint_in_the_output_box():
    layout = {"y": slice(0, 1), "y_set": slice(1, 2)}
    seen = []
    trim = IntegralTrim(
        lambda o: seen.append(o.clone()) or torch.zeros(1, 1),
        layout,
        gain=1.0,
        window=1.0,
        y_low=torch.tensor([0.0]),
        y_high=torch.tensor([10.0]),
    )
    trim.reset(1)
    for _ in range(5):  # the output cannot reach 10: the trim must not wind up past the box
        trim(torch.tensor([[9.5, 10.0]]))
    assert all(float(o[0, 1]) <= 10.0 for o in seen)
    assert float(trim.z.abs().max()) == 0.0


@pytest.mark.parametrize(
    "kwargs, layout, match",
    [
        ({"gain": 0.0}, None, "gain must be in"),
        ({"gain": float("nan")}, None, "gain must be in"),
        ({"gain": 1.5}, None, "gain must be in"),
        ({"window": 0.0}, None, "window must be > 0"),
        ({"window": float("nan")}, None, "window must be > 0"),
        ({}, {"y": slice(0, 1)}, "needs the 'y_set' block"),
    ],
)
def test_trim_rejects_bad_settings(kwargs, layout, match):
    layout = layout or {"y": slice(0, 1), "y_set": slice(1, 2)}
    with pytest.raises(ValueError, match=match):
        IntegralTrim(lambda o: o, layout, **kwargs)


def test_trimmed_actor_keeps_one_trim_per_plant_and_restarts_it_at_is_init():
    from torchrl_pc.agents import TrimmedActor

    layout = {"y": slice(0, 1), "y_set": slice(1, 2)}
    act = TrimmedActor(lambda o: o[:, 1:2].clone(), layout, gain=0.5, window=1.0)
    obs = torch.tensor([[0.9, 1.0], [0.8, 1.0]])
    first = torch.tensor([[True], [True]])
    act(obs, first)  # z = 0.05, 0.1
    assert torch.allclose(act.state["z"], torch.tensor([[0.05], [0.1]]))
    out = act(obs, torch.tensor([[False], [True]]))  # copy 1 starts a new episode
    assert torch.allclose(out, torch.tensor([[1.05], [1.0]]))
    saved = act.state
    act.state = None
    act(obs, first)
    act.state = saved  # restoring the state (a checkpoint) gives the same next action
    assert torch.allclose(act(obs, ~first), torch.tensor([[1.1], [1.1]]))


def _hold_trim(hold, gain=0.5):
    layout = {"y": slice(0, 1), "y_set": slice(1, 2)}
    return IntegralTrim(lambda o: o[:, 1:2].clone(), layout, gain=gain, window=0.1, hold=hold)


def test_hold_leaves_a_setpoint_transient_alone_then_integrates_any_error():
    trim = _hold_trim(hold=3)
    trim.reset(1)
    far = torch.tensor([[0.0, 1.0]])  # starts 1.0 from its setpoint: a setpoint step
    for _ in range(3):  # samples 0, 1, 2 after the step: no integration, whatever |e|
        assert torch.allclose(trim(far), torch.tensor([[1.0]]))
    assert torch.allclose(trim(far), torch.tensor([[1.0]]))  # sample 3 integrates ...
    assert torch.allclose(trim(far), torch.tensor([[1.5]]))  # ... z = 0.5 * 1.0 fed on
    trim(torch.tensor([[0.0, 2.0]]))  # a new setpoint restarts the hold: z kept, not grown
    assert torch.allclose(trim.z, torch.tensor([[1.0]]))
    assert torch.allclose(trim(torch.tensor([[0.0, 2.0]])), torch.tensor([[3.0]]))
    assert torch.allclose(trim.z, torch.tensor([[1.0]]))  # still inside the hold


def test_hold_integrates_a_load_at_once_when_the_episode_starts_at_rest():
    trim = _hold_trim(hold=50, gain=0.25)
    trim.reset(2)
    at_rest = torch.tensor([[1.0, 1.0], [0.0, 1.0]])  # copy 0 at its setpoint, copy 1 far
    trim(at_rest)
    loaded = torch.tensor([[0.6, 1.0], [0.6, 1.0]])  # an output load of -0.4, far > window
    trim(loaded)
    assert torch.allclose(trim.z, torch.tensor([[0.1], [0.0]]))  # only the one at rest


def test_trimmed_actor_state_carries_the_hold():
    from torchrl_pc.agents import TrimmedActor

    layout = {"y": slice(0, 1), "y_set": slice(1, 2)}
    act = TrimmedActor(lambda o: o[:, 1:2].clone(), layout, gain=0.5, window=0.1, hold=2)
    obs, first = torch.tensor([[0.0, 1.0]]), torch.tensor([[True]])
    act(obs, first)
    act(obs, ~first)
    saved = act.state
    assert saved["age"].item() == 1.0
    twin = TrimmedActor(lambda o: o[:, 1:2].clone(), layout, gain=0.5, window=0.1, hold=2)
    twin.state = saved
    for _ in range(3):
        assert torch.allclose(act(obs, ~first), twin(obs, ~first))


def test_auto_trim_follows_the_fopdt_fit_and_the_band():
    from torchrl_pc.agents import auto_trim
    from torchrl_pc.plants import fopdt, inverse_response

    # fopdt: theta 3 -> dt / (2 theta) = 0.167, capped at 0.1
    assert auto_trim(fopdt(), band_from=60) == {"gain": 0.1, "hold": 60}
    # inverse response: its effective delay ~10.6 min (zero and lags) -> ~0.047
    assert auto_trim(inverse_response(), band_from=56)["gain"] == pytest.approx(0.047, abs=2e-3)


@pytest.mark.parametrize("hold", [-1, 1.5, True])
def test_bad_hold_is_refused(hold):
    with pytest.raises(ValueError, match="hold must be an integer"):
        _hold_trim(hold=hold)


def test_eval_trim_auto_is_off_on_the_paper_plants_and_load_rejecting_elsewhere():
    from torchrl_pc.plants import fopdt, paper_machine
    from torchrl_pc.training.config import EvalConfig
    from torchrl_pc.training.judge import resolve_trim

    auto = EvalConfig()
    assert resolve_trim(auto, paper_machine(), band_from=20) is None
    assert resolve_trim(auto, distillation_column(), band_from=20) is None
    assert resolve_trim(auto, fopdt(), band_from=60) == {"gain": 0.1, "window": 0.1, "hold": 60}
    # a gain set by hand keeps the window rule on the paper's plants (the column recipe)
    column = resolve_trim(EvalConfig(trim_gain=0.2), distillation_column(), band_from=20)
    assert column == {"gain": 0.2, "window": 0.1, "hold": None}
    assert resolve_trim(EvalConfig(trim_gain=None), fopdt(), band_from=60) is None
    assert resolve_trim(EvalConfig(trim_hold=None), fopdt(), band_from=60)["hold"] is None
    assert resolve_trim(EvalConfig(trim_gain=0.3, trim_hold=7), fopdt(), band_from=60) == {
        "gain": 0.3,
        "window": 0.1,
        "hold": 7,
    }


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"trim_gain": "on"}, "eval.trim_gain='on': must be null, auto or a number"),
        ({"trim_gain": 1.5}, "eval.trim_gain=1.5: must be in"),
        ({"trim_hold": "later"}, "eval.trim_hold='later': must be null, auto or an integer"),
        ({"trim_hold": -3}, "eval.trim_hold=-3: must be an integer >= 0"),
    ],
)
def test_bad_eval_trim_values_name_the_key(kwargs, match):
    from torchrl_pc.training.config import EvalConfig

    with pytest.raises(ValueError, match=match):
        EvalConfig(**kwargs)
