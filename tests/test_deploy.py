"""The deployed controller without torch: ``controller.onnx`` run by
``torchrl_pc.deploy.Controller`` equals the env evaluation of the same controller."""

import json
import subprocess
import sys

import numpy as np
import pytest
import torch

from torchrl_pc.agents import IntegralTrim
from torchrl_pc.agents.integral_trim import trim_settings
from torchrl_pc.deploy import Controller
from torchrl_pc.evaluation.scenarios import run_scenario, scenarios_for
from torchrl_pc.training import train
from torchrl_pc.run_record import ONNX_FILE, RunRecord, StatefulPolicy, load_policy
from torchrl_pc.training.run_dir import LOCK_FILE

from conftest import ROOT, closed_loop

# the tests share the module's two trained runs (`runs`): one worker trains them once
pytestmark = pytest.mark.xdist_group("deploy_runs")


def test_importing_the_deploy_module_imports_no_torch():
    code = (
        "import sys, torchrl_pc.deploy as d; "
        "bad = [m for m in ('torch', 'torchrl', 'tensordict') if m in sys.modules]; "
        "assert not bad, bad; print(d.Controller.__name__)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    assert out.returncode == 0 and out.stdout.strip() == "Controller", out.stderr[-2000:]


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """Three short runs (their controllers need not be good, only the same everywhere):
    fopdt with its load-rejecting trim and a 3-sample input history, the same with a policy
    with memory (a GRU, its state carried by the controller), and the column with a trim
    and output and input histories (MIMO)."""
    from torchrl_pc.training import compose_recipe

    from conftest import CONFIG_DIR

    out = {}
    for name, recipe, overrides in [
        ("siso", "ddpg_siso", ["plant=fopdt"]),
        ("siso_gru", "ddpg_siso", ["plant=fopdt", "agent.memory=gru", "agent.memory_size=8"]),
        (
            "mimo",
            "ddpg_mimo",
            ["eval.trim_gain=0.2", "env.observation=manual", "env.history_y=2", "env.history_u=2"],
        ),
    ]:
        base = ["logger.backend=none", "collector.total_frames=2048", "eval.every_frames=1024"]
        cfg = compose_recipe(recipe, base + overrides, config_dir=CONFIG_DIR)
        d = tmp_path_factory.mktemp(name)
        train(cfg, d, progress=False)
        out[name] = d
    return out


def _deployed_iae(ctrl: Controller, scenario, plant, env_kwargs):
    """Per-episode IAE of the numpy controller closing the loop on the scenario's env."""

    def step(y, y_set):
        return torch.from_numpy(ctrl.step(y.numpy(), y_set.numpy())).float()

    def start(td):
        ctrl.reset(td["y_measured"].numpy(), u0=td["u"].numpy())

    iae, inputs = closed_loop(step, scenario, plant, env_kwargs, start=start)
    # inside the env's input box (the plant's: eval_env holds no bounds), compared in
    # float64, so a float32 input rounded past a bound fails
    box, u = plant.u_bounds, inputs.double()
    assert ((u >= box.low) & (u <= box.high)).all()
    return iae


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["siso", "siso_gru", "mimo"])
@pytest.mark.parametrize("scenario", ["nominal", "disturbance_step_input"])
def test_deployed_controller_equals_the_env_evaluation(runs, kind, scenario):
    run = runs[kind]
    record = RunRecord.read(run)
    summary = record.summary
    assert summary["policy"]["controller"] == "controller.onnx" and summary["trim"] is not None
    plant = record.plant
    onnx = load_policy(run / ONNX_FILE)  # a recurrent one is stateful, reset by the trim
    bare = onnx if isinstance(onnx, StatefulPolicy) else (lambda o: onnx(o.float()))
    memory = "recurrent_state" in Controller.load(run).state_names
    assert memory == (kind == "siso_gru") == isinstance(onnx, StatefulPolicy)
    evaluated = IntegralTrim(
        bare,
        record.layout,
        **trim_settings(summary["trim"], plant.y_bounds, plant=plant),  # fmt: skip
    )
    sc = scenarios_for(plant)[scenario]
    ref = run_scenario(sc, evaluated, plant, **summary["eval_env"])["episodes"]["iae"]
    got = _deployed_iae(Controller.load(run), sc, plant, summary["eval_env"])
    assert torch.allclose(got, ref, rtol=0, atol=1e-6), (got - ref).abs().max()
    leftovers = [p.name for p in run.iterdir() if p.name.startswith(".") and p.name != LOCK_FILE]
    assert not leftovers, leftovers  # every ONNX file holds its weights itself


@pytest.mark.slow
def test_controller_bad_input_names_what_is_wrong(runs, tmp_path):
    with pytest.raises(ValueError, match=r"controller.onnx: no such file"):
        Controller.load(tmp_path)
    ctrl = Controller.load(runs["siso"])
    with pytest.raises(RuntimeError, match=r"call reset"):
        ctrl.step([1.0], [2.0])
    with pytest.raises(ValueError, match=r"y0 must be finite, one row of 1"):
        ctrl.reset([1.0, 2.0, float("nan")])
    ctrl.reset(np.array([[1.0], [2.0]]))  # two loops
    assert ctrl.step([[1.0], [2.0]], [3.0]).shape == (2, 1)  # one setpoint for both
    with pytest.raises(ValueError, match=r"runs 2 loops, got 3"):
        ctrl.step([[1.0], [2.0], [3.0]], [3.0])


@pytest.mark.slow
def test_evaluate_recipe_adds_the_model_error_section(runs, capsys):
    """`recipes/evaluate.py run=<dir> model_error=true`: the table of every variant and
    controller in report.md, its figure, and the results in metrics.json (the recipe's
    config as hydra composes it from that command line, evaluated in this process: a new
    one would spend 7 s importing what this worker holds; the recipe as a process:
    tests/test_training.py)."""
    from torchrl_pc.recipes.evaluate import evaluate
    from torchrl_pc.training import compose_recipe

    run = runs["siso"]
    evaluate(compose_recipe("evaluate", [f"run={run}", "scenarios=[nominal]", "model_error=true"]))
    out, err = capsys.readouterr()
    # the progress bar (stderr) names each item as it starts and ends full
    assert "model error, gain x1.4, delay +2: MPC, true plant (oracle)" in err
    assert "100%" in err and "done" in err
    assert "model error, ddpg + trim: worst IAE" in out
    report = (run / "report" / "report.md").read_text()
    assert "## Model error" in report and "| gain x0.7, delay -1 |" in report
    assert (run / "report" / "model_error.png").is_file()
    grid = json.loads((run / "report" / "metrics.json").read_text())["model_error"]
    assert len(grid) == 11 and grid["nominal"]["MPC, true plant (oracle)"]["frac_settled"] == 1
