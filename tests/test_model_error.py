"""Model error: plant families in the batched env, the model-error evaluation, the
limit-cycle detector and the trim's anti-windup at the input bounds."""

import math

import control
import numpy as np
import pytest
import torch

from torchrl_pc.agents import IntegralTrim
from torchrl_pc.agents.integral_trim import trim_settings
from torchrl_pc.baselines import MPCController, PIController
from torchrl_pc.envs import ProcessControlEnv
from torchrl_pc.evaluation.family_criterion import FamilyCriterion, extreme_members
from torchrl_pc.evaluation.model_error import (
    ModelVariant,
    limit_cycle,
    on_true_plant,
    run_model_error,
    true_plant,
)
from torchrl_pc.plants import DISTILLATION_GAINS, distillation_column, fopdt, paper_machine, sopdt
from torchrl_pc.plants.family import PlantFamily
from torchrl_pc.training.builders import make_environment, make_family_from_config
from torchrl_pc.training.config import EnvConfig

F64 = torch.float64


def _env_outputs(env, inputs):
    """The env's noise-free outputs ``[N, T+1, n_y]`` under ``inputs [N, T, n_u]`` from rest."""
    td = env.reset()
    ys = [td["y"]]
    for t in range(inputs.shape[1]):
        td = env.step(td.set("action", inputs[:, t].float()))["next"]
        ys.append(td["y"])
    return td, torch.stack(ys, 1)


def _forced(sys_c, dt, delay, u, y0_rest_u):
    """python-control's response of ``sys_c`` (ZOH at ``dt``) with input dead times
    ``delay`` per input to ``u [T, n_u]``, from rest under the constant ``y0_rest_u``."""
    sysd = control.c2d(control.ss(sys_c), dt)
    t_len, n_u = u.shape
    shifted = np.empty_like(u)
    for j in range(n_u):
        d = delay[j]
        shifted[:, j] = np.concatenate([np.full(d, y0_rest_u[j]), u[: t_len - d, j]])
    x0 = np.linalg.solve(np.eye(sysd.nstates) - sysd.A, sysd.B @ y0_rest_u)
    resp = control.forced_response(sysd, T=np.arange(t_len) * dt, U=shifted.T, X0=x0)
    return np.atleast_2d(resp.outputs).T  # [T, n_y]


def test_siso_members_simulate_as_python_control_does():
    """Three members of sopdt's family: gain g, time k, dead time d give g e^(-ds) /
    ((10 k s + 1)(4 k s + 1)), discretised by python-control, to rounding."""
    plant = sopdt()
    fam = PlantFamily(plant, gain=(0.7, 1.4), time=(0.6, 1.6), delay=(-1, 2))
    env = ProcessControlEnv(plant, batch_size=[3], family=fam, seed=4, settle_steps=0,
                            max_steps=500)  # fmt: skip
    u = 5.0 + 5.0 * torch.rand(3, 80, 1, generator=torch.Generator().manual_seed(1), dtype=F64)
    td0 = env.reset()
    g, k, d = td0["plant_gain"], td0["plant_time"], td0["plant_delay"]
    env2 = ProcessControlEnv(plant, batch_size=[3], family=fam, seed=4, settle_steps=0,
                             max_steps=500)  # fmt: skip
    _, ys = _env_outputs(env2, u)
    assert len({tuple(r) for r in torch.cat([g, k, d.double()], 1).tolist()}) == 3
    for i in range(3):
        gi, ki, di = float(g[i]), float(k[i]), int(d[i])
        sys_c = control.tf([gi], [40.0 * ki**2, 14.0 * ki, 1.0])
        u_rest = float(ys[i, 0, 0]) / gi  # at rest at y0: the input that holds it
        ref = _forced(sys_c, 1.0, [di], u[i].float().double().numpy(), np.array([u_rest]))
        np.testing.assert_allclose(ys[i, 1:-1, 0].numpy(), ref[1:, 0], atol=1e-9)


def test_mimo_members_simulate_as_python_control_does():
    """The column with input-gain error per input, a time scale and a dead time per input."""
    plant = distillation_column()
    fam = PlantFamily(plant, gain=[(0.8, 1.2), (0.8, 1.2)], time=(0.7, 1.4), delay=(0, 2))
    members = {
        "gain": torch.tensor([[0.8, 1.2], [1.1, 0.9], [1.0, 1.0]], dtype=F64),
        "time": torch.tensor([[0.7], [1.4], [1.0]], dtype=F64),
        "delay": torch.tensor([[2, 0], [1, 1], [0, 2]]),
    }
    env = ProcessControlEnv(plant, batch_size=[3], family=fam, members=members,
                            settle_steps=0, max_steps=500, seed=0)  # fmt: skip
    gen = torch.Generator().manual_seed(2)
    u = 10.0 + 30.0 * torch.rand(3, 40, 2, generator=gen, dtype=F64)
    _, ys = _env_outputs(env, u)
    gains = torch.as_tensor(DISTILLATION_GAINS, dtype=F64)
    for i in range(3):
        g, k = members["gain"][i].numpy(), float(members["time"][i])
        num = [[[float(gains[r, c]) * g[c]] for c in range(2)] for r in range(2)]
        den = [[[75.0 * k, 1.0]] * 2 for _ in range(2)]
        sys_c = control.tf(num, den)
        u_rest = np.linalg.solve(gains.numpy() * g, ys[i, 0].numpy())
        u_i = u[i].float().double().numpy()  # the env's actions are float32
        ref = _forced(sys_c, 10.0, members["delay"][i].tolist(), u_i, u_rest)
        np.testing.assert_allclose(ys[i, 1:-1].numpy(), ref[1:], atol=1e-9)


def test_family_draws_are_in_range_log_uniform_and_seeded():
    fam = PlantFamily(fopdt(), gain=(0.5, 2.0), time=(0.6, 1.6), delay=(-1, 2))
    p = fam.sample(20_000, torch.Generator().manual_seed(0))
    g, k, d = p["gain"], p["time"], p["delay"]
    assert g.min() >= 0.5 and g.max() <= 2.0 and k.min() >= 0.6 and k.max() <= 1.6
    # log-uniform: log g uniform on [log 0.5, log 2], mean 0, a quarter of them below 1/sqrt(2)
    assert abs(float(torch.log(g).mean())) < 0.02
    assert abs(float((g < 2**-0.5).double().mean()) - 0.25) < 0.02
    assert abs(float(torch.log(k).mean()) - 0.5 * math.log(0.6 * 1.6)) < 0.02
    counts = torch.bincount(d.flatten(), minlength=6)[2:6].double() / d.numel()
    assert torch.allclose(counts, torch.full((4,), 0.25, dtype=F64), atol=0.02)  # delays 2..5
    again = fam.sample(20_000, torch.Generator().manual_seed(0))
    assert all(torch.equal(p[key], again[key]) for key in p)
    e1 = ProcessControlEnv(fopdt(), batch_size=[16], family=fam, seed=3)
    e2 = ProcessControlEnv(fopdt(), batch_size=[16], family=fam, seed=3)
    e3 = ProcessControlEnv(fopdt(), batch_size=[16], family=fam, seed=4)
    t1, t2, t3 = e1.reset(), e2.reset(), e3.reset()
    assert torch.equal(t1["plant_gain"], t2["plant_gain"])
    assert not torch.equal(t1["plant_gain"], t3["plant_gain"])


def test_members_are_redrawn_at_each_reset_and_resume_exactly():
    fam = PlantFamily(fopdt(), gain=(0.7, 1.4), delay=(-1, 2))
    env = ProcessControlEnv(fopdt(), batch_size=[4], family=fam, seed=0, max_steps=5,
                            history_u=5)  # fmt: skip
    td = env.reset()
    first = td["plant_gain"].clone()
    a = torch.full((4, 1), 2.0)
    for _ in range(5):
        _, td = env.step_and_maybe_reset(td.set("action", a))
    assert not torch.equal(first, td["plant_gain"])  # every copy truncated and redrawn
    state = env.state_tensors()
    run = [env.step_and_maybe_reset(td.clone().set("action", a))[1]["y"] for _ in range(12)]
    env.load_state_tensors(state)
    rerun = [env.step_and_maybe_reset(td.clone().set("action", a))[1]["y"] for _ in range(12)]
    assert all(torch.equal(x, y) for x, y in zip(run, rerun, strict=True))


def test_the_observation_does_not_contain_the_drawn_parameters():
    """The observation is [y, y_set, u history] exactly; the parameters are entries of
    their own, and a family env observes as much as the nominal env does."""
    fam = PlantFamily(fopdt(), gain=(0.7, 1.4), time=(0.6, 1.6), delay=(-1, 2))
    env = make_environment(fopdt(), EnvConfig(num_envs=8), seed=0, family=fam)
    nominal = make_environment(fopdt(), EnvConfig(num_envs=8), seed=0)
    assert env.observation_layout.keys() == nominal.observation_layout.keys()
    assert env.history_u == nominal.history_u + 2  # the longest dead time it draws
    td = env.rollout(30, break_when_any_done=False)
    lay, obs = env.observation_layout, td["next", "observation"]
    assert torch.allclose(obs[..., lay["y"]], td["next", "y_measured"].float())
    assert torch.allclose(obs[..., lay["y_set"]], td["next", "y_set"].float())
    hist = obs[..., lay["u_history"]][..., 0]  # the last commanded input
    assert torch.allclose(hist, td["action"][..., 0])
    assert obs.shape[-1] == lay["u_history"].stop
    for key in ("plant_gain", "plant_time", "plant_delay"):
        assert key in td.keys() and key not in env.observation_layout


@pytest.mark.parametrize(
    "family, match",
    [
        ({"gain": [1.4, 0.7]}, r"plant.family.gain=.*lo <= hi"),
        ({"gain": [0.0, 1.4]}, r"plant.family.gain=.*scale must be > 0"),
        ({"time": [-1.0, 2.0]}, r"plant.family.time=.*scale must be > 0"),
        ({"delay": [-1, 1.5]}, r"plant.family.delay=.*whole samples"),
        ({"delay": [[0, 1], [0, 2]]}, r"plant.family.delay=.*give \[lo, hi\]"),
        ({"gain": "0.7"}, r"plant.family.gain='0.7': give \[lo, hi\]"),
        ({"gain": [[0.7, 1.4], [0.7, 1.4]]}, r"plant.family.gain=.*give \[lo, hi\]"),
    ],
)
def test_bad_family_keys_name_the_key(family, match):
    with pytest.raises(ValueError, match=match):
        fam = make_family_from_config(fopdt(), {"name": "fopdt", "family": family})
        ProcessControlEnv(fopdt(), batch_size=[2], family=fam)


def test_a_family_with_unreachable_setpoints_for_some_members_warns():
    with pytest.warns(UserWarning, match=r"cannot hold the setpoints \[9.0, 10.0\]"):
        ProcessControlEnv(paper_machine(), family=PlantFamily(paper_machine(), gain=(0.7, 1.0)))


def test_limit_cycle_detector_on_hand_made_signals():
    t = torch.arange(300.0)
    signals = {
        "sustained sine": (0.3 * torch.sin(2 * math.pi * t / 17), True),
        "square wave": (0.2 * torch.sign(torch.sin(2 * math.pi * t / 30)), True),
        "sine on an offset": (1.0 + 0.1 * torch.sin(2 * math.pi * t / 25), True),
        "decaying sine": (torch.exp(-t / 20) * torch.sin(2 * math.pi * t / 17), False),
        "steady offset": (torch.full_like(t, 0.5), False),
        "first-order settle": (torch.exp(-t / 10), False),
        "tiny ripple": (0.003 * torch.sin(2 * math.pi * t / 17), False),
        "one slow swing": (0.5 * torch.sin(2 * math.pi * t / 400), False),
        "measurement noise": (
            0.002 * torch.randn(300, generator=torch.Generator().manual_seed(0)),
            False,
        ),  # fmt: skip
    }
    got = limit_cycle(torch.stack([s for s, _ in signals.values()]))
    assert dict(zip(signals, got.tolist(), strict=True)) == {k: v for k, (_, v) in signals.items()}
    mimo = torch.stack([signals["steady offset"][0], signals["sustained sine"][0]], -1)
    assert limit_cycle(mimo.unsqueeze(0)).tolist() == [True]  # any output cycling counts


def test_model_error_table_runs_any_controller_on_true_plants():
    plant = fopdt()
    variants = [ModelVariant("nominal"), ModelVariant("gain x1.4, delay +2", gain=1.4, delay=2)]
    out = run_model_error(
        {
            "PI (SIMC)": PIController(plant, tuning="simc"),
            "oracle": on_true_plant(lambda truth: MPCController(truth, horizon=33)),
        },
        plant,
        variants=variants,
    )
    assert list(out) == ["nominal", "gain x1.4, delay +2"]
    for row in out.values():
        assert row["oracle"]["frac_settled"] == 1.0 and row["oracle"]["limit_cycles"] == 0
        assert row["oracle"]["max_offset"] < 1e-3 and row["oracle"]["n_unreachable"] == 0
    hard = out["gain x1.4, delay +2"]
    assert hard["PI (SIMC)"]["median_iae"] > 1.5 * out["nominal"]["PI (SIMC)"]["median_iae"]
    assert hard["PI (SIMC)"]["worst_iae"] >= hard["PI (SIMC)"]["median_iae"]


def test_true_plant_and_unreachable_episodes_are_reported():
    p = true_plant(paper_machine(), ModelVariant("gain x0.7", gain=0.7))
    assert p.name == "paper_machine" and math.isclose(float(p.dc_gain[0, 0]), 0.0875)
    out = run_model_error(
        {"PI": PIController(paper_machine(), tuning="simc")},
        paper_machine(),
        variants=[ModelVariant("gain x0.7", gain=0.7)],
    )
    row = out["gain x0.7"]["PI"]  # setpoints 9 and 10 need u > 100: 2 x 3 starts left out
    assert row["n_unreachable"] == 6 and row["n_episodes"] == 27 and row["frac_settled"] == 1.0


def test_the_family_criterion_judges_the_nominal_plant_and_the_extremes():
    fam = PlantFamily(fopdt(), gain=(0.7, 1.4), delay=(-1, 2))
    members = extreme_members(fam)  # no time range: the nominal, 4 corners, 2 gain ends,
    assert len(members) == 10  # and the dead times 2, 4, 5 at the nominal gain
    assert {"gain": [1.0], "time": 1.0, "delay": [4]} in members
    crit = FamilyCriterion(fam)
    env = crit.make_env(fam.nominal, history_u=5)
    res = crit.evaluate(MPCController(fopdt(), horizon=33), fam.nominal, env=env)
    assert res["summary"]["settled_member_0"] == 1.0  # the nominal plant's own criterion
    assert res["traj"]["y"].shape[0] == crit.sizes[0]
    deadbeat_ish = PIController(fopdt(), tuning="simc", tau_c=0.5)  # too tight for +2 samples
    res = crit.evaluate(deadbeat_ish, fam.nominal, env=env)
    assert not res["solved"] and res["summary"]["settled_member_1"] < 0.5


def test_trim_is_offset_free_on_a_weaker_plant_and_winds_up_no_further_than_the_input():
    """A policy tuned to the model (u = y_set / g) on a plant of 0.7 times the gain: at
    the top of the output box the trim must shift the setpoint beyond the box to get
    the input it needs; where no input in the bounds holds the setpoint, it stops
    integrating at the bound instead of winding up."""
    plant = fopdt()  # gain 2, u in [0, 10], y in [0, 10]
    truth = true_plant(plant, ModelVariant("gain x0.7", gain=0.7))
    layout = {"y": slice(0, 1), "y_set": slice(1, 2), "u_history": slice(2, 5)}
    policy = lambda obs: (obs[:, 1:2] / 2.0).clamp(0, 10)  # noqa: E731
    trim = {"gain": 0.1, "window": 0.1, "hold": 0}
    ctrl = IntegralTrim(policy, layout, **trim_settings(trim, plant.y_bounds, plant=plant))
    old = IntegralTrim(policy, layout, **trim_settings(trim, plant.y_bounds))  # y-box clamp
    env = ProcessControlEnv(truth, batch_size=[2], settle_steps=0, max_steps=400, history_u=3)
    from torchrl_pc.evaluation import run_episodes

    y_set = torch.tensor([[10.0], [10.0]])
    traj = run_episodes(ctrl, env, y0=torch.tensor([[0.0], [10.0]]), y_set=y_set, steps=400)
    assert (traj["y"][:, -50:] - 10.0).abs().max() < 1e-3  # offset-free at the box's top
    traj = run_episodes(old, env, y0=torch.tensor([[0.0], [10.0]]), y_set=y_set, steps=400)
    assert (10.0 - traj["y"][:, -1]).min() > 2.0  # clamped to the y box: 7.0, an offset of 3
    # Gain x0.35: y = 8 needs u = 11.4 > 10. An aggressive policy (u = y_set / 1.5) reaches
    # the bound at a shifted setpoint of 15, and the trim stops there (the box allows 20).
    weak = true_plant(plant, ModelVariant("gain x0.35", gain=0.35))
    env = ProcessControlEnv(weak, batch_size=[1], settle_steps=0, max_steps=400, history_u=3,
                            setpoints="range")  # fmt: skip
    eager = lambda obs: (obs[:, 1:2] / 1.5).clamp(0, 10)  # noqa: E731
    ctrl = IntegralTrim(eager, layout, **trim_settings(trim, plant.y_bounds, plant=plant))
    run_episodes(ctrl, env, y0=torch.tensor([[0.0]]), y_set=torch.tensor([[8.0]]), steps=300)
    fed = 8.0 + float(ctrl.z)
    assert 14.98 <= fed <= 16.0, fed  # the last increment before the bound: 0.1 e


def test_a_family_whose_weakest_member_holds_no_setpoint_is_refused():
    plant = fopdt().replace(y_bounds=(5.0, 10.0))  # setpoints 5..10 need u >= 2.5
    fam = PlantFamily(plant, gain=(0.01, 1.0))  # its weakest: y <= 0.2 with u in [0, 10]
    with pytest.raises(ValueError, match=r"family.gain=.*hold none of the setpoints"):
        ProcessControlEnv(plant, family=fam)


@pytest.mark.slow
@pytest.mark.parametrize("memory", ["none", "gru"])
def test_a_family_trained_fopdt_controller_settles_off_its_model(make_cfg, tmp_path, memory):
    """preset=robust on fopdt, a CI budget: the deployed controller settles every episode
    of a plant with 0.7 times the gain and of one with two more samples of dead time,
    offset-free and without a limit cycle (the nominal-trained one limit-cycles at +2);
    with the history-window MLP and with the policy with memory (agent.memory=gru)."""
    from torchrl_pc.evaluation.report import deployed_controller
    from torchrl_pc.run_record import RunRecord
    from torchrl_pc.training import train

    s = train(
        make_cfg(
            "plant=fopdt",
            "preset=robust",
            "logger.backend=none",
            "seed=0",
            "collector.total_frames=60000",
            "eval.max_wall_time_s=null",  # the frames alone: the same run on a loaded machine
            f"agent.memory={memory}",
        ),  # fmt: skip
        tmp_path,
        progress=False,
    )
    assert s["family"]["delay"] == [[-1, 2]] and s["criterion"] == "siso_scaled_family"
    plant = RunRecord.read(tmp_path).plant
    deployed = deployed_controller(tmp_path)  # inside the trim its summary records
    out = run_model_error(
        {"deployed": deployed},
        plant,
        variants=[ModelVariant("gain x0.7", gain=0.7), ModelVariant("delay +2", delay=2)],
        **s["eval_env"],
    )
    for name, row in out.items():
        r = row["deployed"]
        assert r["frac_settled"] == 1.0 and r["limit_cycles"] == 0, (name, r)
        assert r["max_offset"] < 0.02, (name, r)


def test_a_family_run_trims_every_plant_for_its_worst_member():
    """Off its model a feedforward policy holds offsets, so a family run gets the trim
    on the paper's plants too, tuned for the family (the nominal rule leaves them bare)."""
    from torchrl_pc.training.config import EvalConfig
    from torchrl_pc.training.judge import resolve_trim

    auto = EvalConfig()
    assert resolve_trim(auto, paper_machine(), band_from=20) is None
    fam = PlantFamily(paper_machine(), gain=(0.7, 1.4), delay=(-1, 2))
    assert resolve_trim(auto, paper_machine(), band_from=20, family=fam) == {
        "gain": 0.1,  # dt / (2 (1 + 2) 1.4) = 0.119, capped
        "window": 0.1,
        "hold": 5,
    }
    fam = PlantFamily(fopdt(), gain=(0.7, 1.4), delay=(-1, 2))
    assert resolve_trim(auto, fopdt(), band_from=60, family=fam)["hold"] == 15


def test_evaluate_refuses_a_model_error_value_that_is_not_a_boolean(tmp_path):
    """`evaluate run=<dir> model_error=yes`: the value named, before any work (the recipe's
    config as hydra composes it from the command line; in this process: a new one would
    spend 7 s importing what this worker holds; one line and status 2: tests/test_cli.py)."""
    from torchrl_pc.recipes.evaluate import evaluate
    from torchrl_pc.training import compose_recipe
    from torchrl_pc.validation import ValidationError

    cfg = compose_recipe("evaluate", [f"run={tmp_path}", "model_error=yes"])
    with pytest.raises(ValidationError, match="model_error='yes': must be true or false"):
        evaluate(cfg)
    assert list(tmp_path.iterdir()) == []
