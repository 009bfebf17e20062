"""Families of a nonlinear plant: members as plants of their own, the batched env stepping
each copy's member, the refusals, and the model-error grid of a nonlinear plant."""

import pytest
import torch

from torchrl_pc.baselines import PIController
from torchrl_pc.baselines.nmpc import NMPCController
from torchrl_pc.baselines.operating_point import on_plant
from torchrl_pc.envs import ProcessControlEnv
from torchrl_pc.evaluation.criterion import run_episodes
from torchrl_pc.evaluation.model_error import ModelVariant, model_error_grid, run_model_error
from torchrl_pc.evaluation.report import (
    controllers_for,
    model_error_controllers,
    model_error_section,
)
from torchrl_pc.plants import cstr, van_de_vusse
from torchrl_pc.plants.family import PlantFamily
from torchrl_pc.plants.nonlinear_family import member_plant
from torchrl_pc.training.builders import make_family_from_config
from torchrl_pc.validation import ValidationError

F64 = torch.float64


@pytest.mark.parametrize("factory", [cstr, van_de_vusse])
def test_a_member_linearises_to_the_lti_familys_member_of_the_linearisation(factory):
    """The actuator gain g and time scale k of a nonlinear member are, at the operating
    point, exactly the LTI family's gain and time scale of the linearised model."""
    plant = factory()
    true = member_plant(plant, gain=[1.2], time=0.7)
    assert torch.equal(true.operating_point.x, plant.operating_point.x)
    lti = PlantFamily(plant.linear, gain=(0.5, 2.0), time=(0.5, 2.0)).member(gain=[1.2], time=0.7)
    torch.testing.assert_close(true.linear.A, lti.A, rtol=1e-9, atol=1e-12)
    torch.testing.assert_close(true.linear.B, lti.B, rtol=1e-9, atol=1e-12)


def test_env_rows_step_their_own_members_from_their_own_rest():
    """Three fixed members in one env: each row at rest at its y0 under its own rest input,
    then the same inputs give each row its member's simulation, to rounding."""
    plant = cstr()
    fam = PlantFamily(plant, gain=(0.8, 1.2), time=(0.7, 1.4))
    members = {
        "gain": torch.tensor([[0.8], [1.2], [1.0]], dtype=F64),
        "time": torch.tensor([[1.0], [0.7], [1.4]], dtype=F64),
        "delay": torch.zeros(3, 1, dtype=torch.int64),
    }
    env = ProcessControlEnv(plant, batch_size=[3], family=fam, members=members, seed=0,
                            settle_steps=0, max_steps=40)  # fmt: skip
    y0 = torch.tensor([[0.87], [0.85], [0.91]], dtype=F64)  # rest inputs inside the box
    td = env.reset_to(y0, y0)
    torch.testing.assert_close(td["plant_gain"], members["gain"])
    at_rest = td["u"].clone()
    assert not torch.allclose(at_rest[0], at_rest[1])  # each member its own rest input
    for _ in range(5):  # held at its rest input (as float32 actions), each row stays put
        td = env.step_plants(at_rest.float())
    torch.testing.assert_close(td["y"], y0, rtol=0, atol=1e-5)
    g = torch.Generator().manual_seed(1)
    actions = 295.0 + 7.0 * torch.rand(3, 30, 1, generator=g)  # coolant in its box
    x0 = plant.rest(y0)[0]
    ys, us = [], []
    for t in range(30):
        td = env.step_plants(actions[:, t])
        us.append(td["u"]), ys.append(td["y"])
    u, y = torch.stack(us, 1), torch.stack(ys, 1)
    for i in range(3):
        true = fam.member(gain=members["gain"][i], time=float(members["time"][i]))
        x, _ = true.simulate(u[i], x0[i])
        y_sim = true.output(true.step(x[-1:], u[i, -1:])[0])
        ref = torch.cat([true.output(x[1:]), y_sim])
        torch.testing.assert_close(y[i], ref, rtol=1e-6, atol=1e-6)


def test_the_env_reports_the_members_and_draws_them_again_at_each_reset():
    plant = van_de_vusse()
    fam = PlantFamily(plant, gain=(0.7, 1.4), time=(0.6, 1.6))
    env = ProcessControlEnv(plant, batch_size=[64], family=fam, seed=3, max_steps=4)
    td = env.reset()
    g, k = td["plant_gain"], td["plant_time"]
    assert float(g.min()) >= 0.7 and float(g.max()) <= 1.4 and g.unique().numel() == 64
    assert float(k.min()) >= 0.6 and float(k.max()) <= 1.6
    assert "plant_gain" not in env.observation_layout
    state = env.state_tensors()
    a = torch.zeros(64, 1)
    run = [env.step_and_maybe_reset(td.clone().set("action", a))[1] for _ in range(6)]
    assert not torch.equal(run[-1]["plant_gain"], g)  # truncated at 4 steps and redrawn
    env.load_state_tensors(state)
    rerun = [env.step_and_maybe_reset(td.clone().set("action", a))[1] for _ in range(6)]
    for a_, b_ in zip(run, rerun, strict=True):
        assert torch.equal(a_["y"], b_["y"]) and torch.equal(a_["plant_gain"], b_["plant_gain"])
    assert fam.substeps >= plant.substeps  # the fastest member's count, for every row


def test_dead_time_delays_each_copys_inputs_by_its_own_samples():
    """Members of delay 0, 1 and 2 samples (one with its gain and time off too), started at
    the operating point: each row's outputs are its member's simulation, whose inputs
    enter late (the operating input before them)."""
    plant = cstr()
    fam = PlantFamily(plant, gain=(0.8, 1.2), time=(0.7, 1.4), delay=(0, 2))
    assert fam.max_delay == [2]
    members = {
        "gain": torch.tensor([[1.0], [1.0], [1.2]], dtype=F64),
        "time": torch.tensor([[1.0], [1.0], [0.7]], dtype=F64),
        "delay": torch.tensor([[0], [1], [2]]),
    }
    env = ProcessControlEnv(plant, batch_size=[3], family=fam, members=members, seed=0,
                            settle_steps=0, max_steps=40)  # fmt: skip
    y_op = plant.operating_point.y.expand(3, 1)
    env.reset_to(y_op, y_op)
    u = 295.0 + 7.0 * torch.rand(3, 25, 1, generator=torch.Generator().manual_seed(2))
    y = torch.stack([env.step_plants(u[:, t])["y"] for t in range(25)], 1)
    for i in range(3):
        true = fam.member(gain=members["gain"][i], time=float(members["time"][i]),
                          delay=members["delay"][i])  # fmt: skip
        assert true.input_delay == [i]
        _, y_sim = true.simulate(torch.cat([u[i].double(), u[i, -1:].double()]))
        torch.testing.assert_close(y[i], y_sim[1:], rtol=1e-6, atol=1e-6)  # own substeps
    torch.testing.assert_close(y[1, :1], y_op[:1])  # one sample late: nothing moves yet
    late = plant.replace(input_delay=[2])
    x, _ = late.simulate(torch.full((3, 1), 300.0, dtype=F64))
    assert torch.equal(x[2], plant.operating_point.x)  # the operating input until t = 2


def test_members_the_integrator_cannot_follow_are_refused_by_name():
    fam = make_family_from_config(cstr(), {"name": "cstr", "family": {"gain": [0.7, 1.4]}})
    with pytest.raises(ValidationError, match=r"input gain x\[1.4\].*narrow plant.family.gain"):
        ProcessControlEnv(cstr(), batch_size=[2], family=fam)


@pytest.mark.slow
def test_the_nmpc_given_a_delayed_plant_enters_the_inputs_already_given_first():
    """On the cstr with two samples of dead time the NMPC that knows the delay settles the
    step offset-free and with a smaller IAE than the one told no dead time."""
    late = cstr().replace(input_delay=2)
    y0 = torch.tensor([[0.85]], dtype=F64)
    ys = torch.tensor([[0.9]], dtype=F64)
    iae = {}
    for name, model in (("knows", late), ("told none", cstr())):
        env = ProcessControlEnv(late, batch_size=[1], settle_steps=0, max_steps=50, seed=0)
        nmpc = NMPCController(model, horizon=10, max_iter=10)
        traj = run_episodes(nmpc, env, y0=y0, y_set=ys, steps=50)
        iae[name] = float((traj["y"] - traj["y_set"]).abs().sum())
        if name == "knows":
            assert float((traj["y"][:, -10:] - ys).abs().max()) < 1e-4
    assert iae["knows"] < iae["told none"], iae


@pytest.mark.slow
def test_the_model_error_grid_of_a_nonlinear_plant_runs_its_members(tmp_path):
    """The grid of an LTI plant; SIMC PI designed at the operating point runs on each true
    reactor, and the member that ignites (coolant gain x1.4) is skipped with why."""
    plant = cstr()
    assert [v.name for v in model_error_grid(plant)][4:7] == ["time x1.6", "delay +1",
                                                               "delay +2"]  # fmt: skip
    pi = on_plant(lambda m: PIController(m, tuning="simc"), plant)
    variants = [ModelVariant("nominal"), ModelVariant("time x1.6", time=1.6),
                ModelVariant("gain x1.4", gain=1.4)]  # fmt: skip
    out = run_model_error({"PI (SIMC)": pi}, plant, variants=variants)
    nominal, slow = out["nominal"]["PI (SIMC)"], out["time x1.6"]["PI (SIMC)"]
    assert nominal["n_episodes"] == 33 and nominal["frac_settled"] == 1.0
    assert slow["median_iae"] > nominal["median_iae"]  # a slower reactor under the same PI
    assert "not simulated" in out["gain x1.4"]["PI (SIMC)"]["skipped"]
    md = "\n".join(model_error_section(out, tmp_path, title="cstr: model error"))
    assert "| time x1.6 |" in md and "Not run, **gain x1.4**: not simulated" in md
    assert (tmp_path / "model_error.png").exists()


def test_the_oracle_of_a_nonlinear_plants_model_error_table_is_the_nmpc_given_the_truth():
    plant = cstr()
    ctrls = controllers_for(plant, lambda obs: obs[:, :1], mpc_horizon=10)
    cols = model_error_controllers(ctrls, plant, mpc_horizon=10)
    assert list(cols) == ["ddpg", "PI (SIMC)", "MPC (N=10)", "NMPC, true plant (oracle)"]
    truth = member_plant(plant, gain=[0.8], time=1.3)
    oracle = cols["NMPC, true plant (oracle)"](truth)
    assert isinstance(oracle, NMPCController) and oracle.plant is truth and oracle.N == 10
