"""The catalogue of bad inputs across the public API: each raises the documented error
type with a message naming the offending key or value and what is allowed. (The config
keys of every section are in test_config.py, run paths in test_reliability.py.)"""

import sys

import control
import numpy as np
import pytest
import torch

from torchrl_pc.agents import AgentConfig, IntegralTrim, make_agent
from torchrl_pc.baselines import MPCController, PIController
from torchrl_pc.envs import ProcessControlEnv, state_history
from torchrl_pc.envs.setpoints import SetpointSchedule, make_sampler
from torchrl_pc.evaluation import siso_criterion
from torchrl_pc.plants import LTIPlant, distillation_column, paper_machine
from torchrl_pc.training import export_policy, load_policy, train

from conftest import ROOT

nan, inf = float("nan"), float("inf")
P = paper_machine
LAYOUT = {"y": slice(0, 1), "y_set": slice(1, 2)}
tf = control.tf

CASES = [
    # plants
    ("improper tf", lambda: LTIPlant.from_control(tf([1, 0, 0], [1, 1]), dt=1.0), "improper"),
    ("non-finite tf", lambda: LTIPlant.from_control(tf([nan], [1, 1]), dt=1.0), "non-finite"),
    ("no dt", lambda: LTIPlant.from_control(tf([1], [1, 1])), "needs"),
    ("dt = 0", lambda: LTIPlant([[0.5]], [[1]], [[1]], dt=0.0), "dt must be"),
    ("dt < 0", lambda: LTIPlant.from_control(tf([1], [1, 1]), dt=-1.0), "dt must be"),
    ("dt contradicts", lambda: LTIPlant.from_control(tf([1], [1, -0.5], dt=1), dt=2), "contra"),
    ("A not square", lambda: LTIPlant([[1.0, 0.0]], [[1.0]], [[1.0]], dt=1.0), "square"),
    ("B rows", lambda: LTIPlant([[0.5]], [[1.0], [2.0]], [[1.0]], dt=1.0), "B must have 1 rows"),
    ("C cols", lambda: LTIPlant([[0.5]], [[1.0]], [[1.0, 2.0]], dt=1.0), "C must have 1 col"),
    ("D shape", lambda: LTIPlant([[0.5]], [[1]], [[1]], [[1, 0]], dt=1.0), "D must have shape"),
    ("bounds low>=high", lambda: LTIPlant([[0.5]], [[1]], [[1]], dt=1, u_bounds=(2, 1)), "low < h"),
    ("bounds nan", lambda: LTIPlant([[0.5]], [[1]], [[1]], dt=1, u_bounds=(nan, 1)), "finite"),
    ("bounds inf", lambda: LTIPlant([[0.5]], [[1]], [[1]], dt=1, y_bounds=(0, inf)), "finite"),
    ("replace key", lambda: P().replace(gain=2.0), r"unknown \['gain'\]; allowed"),
    # environment
    ("setpoint outside box", lambda: ProcessControlEnv(P(), setpoints=[1.0, 12.0]), "outside"),
    (
        "MIMO setpoint unreachable",
        lambda: ProcessControlEnv(distillation_column(), setpoints=[[0.5, 4.5]]),
        r"\[\[0.5, 4.5\]\] are not reachable.*input bounds",
    ),
    ("unknown reward", lambda: ProcessControlEnv(P(), reward="square"), "reward='square': choose"),
    ("unknown sampler", lambda: ProcessControlEnv(P(), setpoints="rang"), "kind 'rang'; use"),
    ("negative noise", lambda: ProcessControlEnv(P(), output_noise_var=-1.0), "output_noise_var"),
    ("nan noise", lambda: ProcessControlEnv(P(), input_noise_var=nan), "input_noise_var"),
    ("negative move penalty", lambda: ProcessControlEnv(P(), move_penalty=-0.5), "move_penalty"),
    ("zero history windows", lambda: state_history(P(), windows=0), "windows=0: must be an int"),
    ("zero episode", lambda: ProcessControlEnv(P(), max_steps=0), "max_steps=0: must be an int"),
    ("zero plants", lambda: ProcessControlEnv(P(), batch_size=[0]), "batch_size must be"),
    (
        "bad spread",
        lambda: make_sampler(
            {"kind": "reachable", "max_spread": -1},
            distillation_column(),
            distillation_column().u_bounds,
            distillation_column().y_bounds,
        ),
        "max_spread",
    ),  # noqa: E501
    ("schedule order", lambda: SetpointSchedule([5, 2], [[1.0], [2.0]]), "strictly increasing"),
    # agent
    ("unknown exploration", lambda: AgentConfig(exploration="pink"), "agent.exploration='pink'"),
    ("sigma order", lambda: AgentConfig(sigma_init=0.1, sigma_end=0.5), "agent.sigma_end=0.5"),
    ("action mode", lambda: AgentConfig(action_mode="sigmoid"), "agent.action_mode='sigmoid'"),
    ("action layer", lambda: AgentConfig(critic_action_layer=5), "agent.critic_action_layer=5"),
    ("trim gain", lambda: IntegralTrim(lambda o: o, LAYOUT, gain=2.0), r"gain must be in \(0, 1\]"),
    # baselines
    ("MPC horizon", lambda: MPCController(P(), horizon=0), "horizon must be >= 1, got 0"),
    ("PI lambda", lambda: PIController(P(), lam=-1.0), "lambda must be a positive time"),
    # export and load
    ("export non-actor", lambda: export_policy(torch.nn.Linear(2, 1), "."), "needs an ActorNet"),
    ("load missing", lambda: load_policy("no/such/policy.pt2"), "no/such/policy.pt2: no such file"),
    ("load not a policy", lambda: load_policy(ROOT / "pyproject.toml"), "not an exported policy"),
]


@pytest.mark.parametrize("build,match", [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_bad_input_is_named(build, match, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises((ValueError, TypeError), match=match):
        build()


def test_catalogue_size():
    from test_config import BAD

    assert len(CASES) + len(BAD) >= 30 + 20


def test_bad_actions_are_named():
    env = ProcessControlEnv(P(), batch_size=[2])
    td = env.reset()
    for action, match in [
        (torch.zeros(2, 3), r"shape \[N, n_u\] = \[2, 1\], got \[2, 3\]"),
        (torch.tensor([[1.0], [nan]]), "non-finite entries"),
        (torch.tensor([[inf], [1.0]]), "non-finite entries"),
        (torch.tensor([[1], [2]]), "floating-point tensor, got dtype torch.int64"),
    ]:
        with pytest.raises(ValueError, match=match):
            env.step(td.clone().set("action", action))


def test_criterion_rejects_an_env_that_ends_episodes_early():
    crit = siso_criterion()
    env = ProcessControlEnv(P(), batch_size=[len(crit.y0)], settle_steps=5)
    with pytest.raises(ValueError, match="settle_steps=0"):
        crit.evaluate(lambda o: torch.zeros(o.shape[0], 1), P(), env=env)


def test_default_setpoints_keep_only_the_reachable_integers():
    """A plant whose bounded input cannot hold the whole output box trains on what it can."""
    p = LTIPlant([[0.5]], [[0.25]], [[1.0]], dt=1.0, u_bounds=(0, 10), y_bounds=(0, 10))
    env = ProcessControlEnv(p)  # gain 0.5: u in [0, 10] holds y in [0, 5]
    assert env.setpoint_sampler.values.flatten().tolist() == [0, 1, 2, 3, 4, 5]
    with pytest.raises(ValueError, match=r"\[\[7.0\]\] are not reachable"):
        ProcessControlEnv(p, setpoints=[2.0, 7.0])


@pytest.mark.slow
def test_evaluate_rejects_a_policy_of_another_plant(tmp_path, monkeypatch, capsys):
    """A policy copied from a column run into a paper-machine run: named, not a torch
    shape error from inside a scenario. The evaluate recipe's command line runs in this
    worker (``torchrl-pc evaluate``: its hydra app, its exit status and stderr; the recipe
    as a process: tests/test_training.py): two more processes would spend 15 s importing
    what this one holds."""
    import shutil
    from contextlib import chdir

    from torchrl_pc.cli import main

    def evaluate(run):
        monkeypatch.setattr(sys, "argv", list(sys.argv))  # hydra's argv, restored after
        with pytest.raises(SystemExit) as exit_:
            main(["evaluate", f"run={run}"])
        return exit_.value.code, capsys.readouterr().err

    siso = tmp_path / "siso"
    small = {"logger": {"backend": "none"}, "collector": {"total_frames": 1024},
             "export": {"onnx": False}}  # fmt: skip
    train(small, siso, progress=False)
    col_env = ProcessControlEnv(distillation_column(), batch_size=[1])
    export_policy(make_agent(col_env).actor_net, tmp_path / "column")
    shutil.copy(tmp_path / "column" / "policy.pt2", siso / "policy.pt2")
    capsys.readouterr()
    code, err = evaluate(siso)
    assert code == 2, err[-2000:]
    assert "exported for another plant" in err and "Traceback" not in err, err[-2000:]
    np.testing.assert_equal((siso / "report" / "metrics.json").exists(), False)
    missing = tmp_path / "missing"  # named, and nothing created on the way
    with chdir(tmp_path):  # where a user's shell would be
        code, err = evaluate(missing)
    assert code == 2 and f"run={missing}: no such directory" in err, err[-2000:]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["column", "siso"]


def test_the_package_raises_its_own_validation_error_for_bad_input():
    """Every ``ValueError`` the package raises is a ``ValidationError`` (a ``ValueError``),
    so the recipes can print it as one line while other exceptions keep their traceback."""
    import ast

    from conftest import ROOT

    plain = []
    for path in sorted((ROOT / "torchrl_pc").rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Raise) and node.exc is not None:
                call = node.exc.func if isinstance(node.exc, ast.Call) else node.exc
                if isinstance(call, ast.Name) and call.id == "ValueError":
                    plain.append(f"{path.relative_to(ROOT)}:{node.lineno}")
    assert not plain, plain
