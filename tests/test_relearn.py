"""Identification from transitions (plants/identification.py) and model-based online
re-learning (training/relearn.py, ``relearn.model_based``)."""

import json

import control
import numpy as np
import pytest
import torch

from torchrl_pc.agents.integral_trim import IntegralTrim
from torchrl_pc.evaluation.criterion import criterion_for
from torchrl_pc.evaluation.report import deployed_controller
from torchrl_pc.plants.identification import fit_arx
from torchrl_pc.training import load_policy, make_plant_from_config, train
from torchrl_pc.training.builders import make_environment
from torchrl_pc.training.config import EnvConfig, make_config
from torchrl_pc.training.relearn import relearn


def _random_transitions(plant, steps=300, seed=0):
    env = make_environment(plant, EnvConfig(), num_envs=4, seed=seed)
    g = torch.Generator().manual_seed(seed)
    lo, hi = env.u_box.low, env.u_box.high
    td = env.reset()
    rows = []
    for _ in range(steps):
        td["action"] = lo + (hi - lo) * torch.rand(4, plant.n_u, generator=g)
        out = env.step(td)
        rows.append(out.select("observation", "action", ("next", "observation")).clone())
        td = env.step_mdp(out) if not out["next", "done"].any() else env.reset()
    return torch.stack(rows).reshape(-1), env


@pytest.mark.parametrize("name", ["paper_machine", "sopdt", "inverse_response", "fopdt"])
def test_arx_fit_recovers_the_plant_from_the_policy_observation(name):
    """Noise-free transitions of a catalogue plant (dead time, second order, inverse
    response): the ARX model on the auto-sized observation predicts one step exactly and
    has the plant's step response."""
    plant = make_plant_from_config({"name": name})
    data, env = _random_transitions(plant)
    fit = fit_arx(data["observation"], data["action"], data["next", "observation"],
                  env.observation_layout, dt=plant.dt)  # fmt: skip
    assert fit["rms_residual"] < 1e-6 * float(plant.y_bounds.high[0] - plant.y_bounds.low[0])
    model = control.tf(fit["num"], fit["den"], fit["dt"])
    true = control.ss(
        plant.A.numpy(), plant.B.numpy(), plant.C.numpy(), plant.D.numpy(), plant.dt
    )  # fmt: skip  (the dead time is in its states)
    t = np.arange(60) * plant.dt
    _, y_model = control.step_response(model, T=t)
    _, y_true = control.step_response(true, T=t)
    np.testing.assert_allclose(np.squeeze(y_model), np.squeeze(y_true), atol=1e-6)


def test_arx_fit_rejects_what_it_cannot_identify():
    layout = {"y": slice(0, 2), "y_set": slice(2, 4)}
    with pytest.raises(ValueError, match="one-output, one-input plants; the data have 2"):
        fit_arx(torch.zeros(10, 4), torch.zeros(10, 2), torch.zeros(10, 4), layout, dt=1.0)
    layout = {"y": slice(0, 1), "y_set": slice(1, 2)}
    with pytest.raises(ValueError, match="do not excite"):  # a constant input
        fit_arx(torch.ones(10, 2), torch.ones(10, 1), torch.ones(10, 2), layout, dt=1.0)


def test_model_based_relearning_needs_init_from_and_one_output():
    with pytest.raises(ValueError, match="relearn.model_based=true needs init_from"):
        make_config({"relearn": {"model_based": True}})
    with pytest.raises(ValueError, match="relearn.probe_frames=0"):
        make_config({"relearn": {"probe_frames": 0}})
    cfg = make_config({"plant": {"name": "distillation_column"}, "init_from": "x",
                       "relearn": {"model_based": True}})  # fmt: skip
    with pytest.raises(ValueError, match="one-output, one-input plants"):
        relearn(cfg, "unused")


@pytest.mark.slow
def test_model_based_relearning_holds_the_criterion_again_within_the_plant_time(make_cfg, tmp_path):
    """The journal's plant change (gain x2): the trained policy fails on the changed plant;
    from 32-frame probes on one plant and training on the identified model, the criterion
    holds on the changed plant again within 200 plant seconds (docs/benchmarks/relearn.md:
    the table); noise-free the first probe identifies the plant exactly, so one round."""
    base = train(make_cfg("logger.backend=none", "seed=0"), tmp_path / "base", progress=False)
    assert base["solved"]
    plant = make_plant_from_config({"name": "paper_machine", "gain_scale": 2.0})
    crit = criterion_for(plant)
    old = load_policy(tmp_path / "base")
    assert not crit.evaluate(old, plant)["solved"]  # the change breaks the trained policy
    cfg = make_cfg("plant.gain_scale=2", "logger.backend=none", "seed=0",
                   f"init_from={tmp_path / 'base'}", "relearn.model_based=true",
                   "agent.sigma_init=0.02", "collector.total_frames=30720")  # fmt: skip
    s = relearn(make_config(cfg), tmp_path / "relearn")
    assert s["solved"] and s["plant_seconds"] <= 200, s["rounds"]
    rounds = json.loads((tmp_path / "relearn" / "relearn.json").read_text())["rounds"]
    assert rounds[-1]["plant_seconds"] == s["plant_seconds"] == 32 * len(rounds)
    assert len(rounds) == 1, rounds  # the model run deploys what the check judges (the trim)
    # the exported policy, inside the trim the summary records (the changed plant's own:
    # it is not one of the paper's plants), holds on the changed plant
    model_run = json.loads((tmp_path / "relearn" / "round1" / "model" / "summary.json").read_text())
    assert s["trim"] is not None and model_run["trim"] == s["trim"]
    new = deployed_controller(tmp_path / "relearn")  # the last model run's, its record's
    assert isinstance(new, IntegralTrim) and new.gain == s["trim"]["gain"]
    env = crit.make_env(plant)
    assert crit.evaluate(new, plant, env=env)["solved"]
