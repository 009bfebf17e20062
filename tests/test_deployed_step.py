"""The deployed controller's step (``DeployedController``, what ``controller.onnx`` holds),
closed around the plant step by step, gives the inputs the env evaluation of the same
actor inside the same trim gives: no training, no export (``tests/test_deploy.py`` checks
the exported file on trained runs), so the mutation run can select it."""

import copy

import pytest
import torch

from torchrl_pc.agents import AgentConfig, IntegralTrim, make_agent
from torchrl_pc.agents.deployed import DeployedController, state_names
from torchrl_pc.agents.integral_trim import trim_settings
from torchrl_pc.agents.memory import ExportedRecurrentPolicy, RecurrentActorNet
from torchrl_pc.agents.networks import ExportedPolicy
from torchrl_pc.envs import ProcessControlEnv
from torchrl_pc.evaluation.scenarios import run_scenario, scenarios_for
from torchrl_pc.plants import distillation_column, fopdt

from conftest import closed_loop

TRIM = {"gain": 0.2, "window": 0.5, "hold": 3}

CASES = {  # plant, observation, trim, agent
    "siso_histories_trim": (fopdt, {"history_y": 2, "history_u": 3}, TRIM, {}),
    "siso_bare": (fopdt, {}, None, {}),
    "siso_gru_trim": (fopdt, {"history_u": 1}, TRIM, {"memory": "gru", "memory_size": 4}),
    "mimo_histories_trim": (distillation_column, {"history_y": 1, "history_u": 2}, TRIM, {}),
}


def _actor(plant, options, agent):
    """An untrained actor (fixed seed) of an env observing ``options``."""
    torch.manual_seed(0)
    env = ProcessControlEnv(plant, batch_size=[1], **options)
    cfg = AgentConfig(actor_hidden=[16], critic_hidden=[16], init_scale=1.0, **agent)
    return make_agent(env, cfg).actor_net.eval(), env.observation_layout


def _closed_loop(step, names, scenario, plant, options, memory_size):
    """Per-episode IAE and inputs of ``step`` (a DeployedController) on ``scenario``'s env,
    its state started as ``torchrl_pc.deploy.Controller.reset`` starts it."""
    state = []

    def start(td):
        b = td["y"].shape[0]
        y0, u0 = td["y_measured"].float(), td["u"].float()
        first = {
            "y_hist": y0[:, None].repeat(1, options.get("history_y", 0), 1),
            "u_hist": u0[:, None].repeat(1, options.get("history_u", 0), 1),
            "recurrent_state": torch.zeros(b, 1, memory_size),
            "z": torch.zeros(b, plant.n_y),
            "prev": torch.zeros(b, plant.n_y),
            "age": torch.zeros(b, 1),
            "start": torch.ones(b, 1, dtype=torch.bool),
        }
        state[:] = [first[n] for n in names]

    def deployed(y, y_set):
        u, *nxt = step(y.float(), y_set.float(), *state)
        not_start = [torch.zeros(y.shape[0], 1, dtype=torch.bool)] if "start" in names else []
        state[:] = nxt + not_start
        return u

    return closed_loop(deployed, scenario, plant, options, start=start)


@pytest.mark.parametrize("case", list(CASES))
def test_the_deployed_step_is_the_evaluated_controller(case):
    make_plant, options, trim, agent = CASES[case]
    plant = make_plant()
    actor, layout = _actor(plant, options, agent)
    settings = None if trim is None else trim_settings(trim, plant.y_bounds, plant=plant)
    recurrent = isinstance(actor, RecurrentActorNet)
    exported = (ExportedRecurrentPolicy if recurrent else ExportedPolicy)(copy.deepcopy(actor))
    step = DeployedController(
        exported.eval(), layout, u_low=plant.u_bounds.low, u_high=plant.u_bounds.high,
        trim_kwargs=settings,
    ).eval()  # fmt: skip
    names = state_names(options.get("history_y", 0), options.get("history_u", 0),
                        trim is not None, recurrent)  # fmt: skip
    assert step.names == names
    bare = actor.controller()
    evaluated = bare if trim is None else IntegralTrim(bare, layout, **settings)
    scenario = scenarios_for(plant)["nominal"]
    ref = run_scenario(scenario, evaluated, plant, **options)["episodes"]["iae"]
    memory_size = actor.memory_size if recurrent else 0
    iae, inputs = _closed_loop(step, names, scenario, plant, options, memory_size)
    assert torch.allclose(iae.double(), ref.double(), rtol=1e-4, atol=1e-3), (iae - ref).abs().max()
    low, high = plant.u_bounds.low.float(), plant.u_bounds.high.float()
    assert ((inputs >= low) & (inputs <= high)).all()  # clipped as the env clips
    assert inputs.std(1).max() > 0, "a controller that never moves tests nothing"
