"""The typed config: every preset composes the whole schema; bad values fail by name."""

import dataclasses
import sys

import pytest
from omegaconf import OmegaConf

from torchrl_pc.training import train
from torchrl_pc.training.config import TrainConfig, make_config

from conftest import CONFIG_DIR, ROOT

PRESETS = sorted(p.stem for p in (CONFIG_DIR / "preset").glob("*.yaml"))
RECIPES = ("ddpg_siso", "ddpg_mimo")


def _schema_keys(node=TrainConfig, prefix=""):
    keys = set()
    for f in dataclasses.fields(node):
        sub = f.default_factory if callable(f.default_factory) else None
        if sub is not None and dataclasses.is_dataclass(sub):
            keys |= _schema_keys(sub, f"{prefix}{f.name}.")
        else:
            keys.add(f"{prefix}{f.name}")
    return keys


def _composed_keys(cfg, prefix=""):
    keys = set()
    for k, v in cfg.items():
        if isinstance(v, dict) and f"{prefix}{k}" not in ("plant.kwargs",):
            if v and f"{prefix}{k}" not in ("env.setpoints", "plant.tf"):
                keys |= _composed_keys(v, f"{prefix}{k}.")
                continue
        keys.add(f"{prefix}{k}")
    return keys


def test_presets_found():
    assert {"fast", "paper", "noise_robust", "sample_efficient"} <= set(PRESETS)


@pytest.mark.parametrize("recipe", RECIPES)
@pytest.mark.parametrize("preset", PRESETS)
def test_every_preset_composes_the_whole_schema(make_cfg, recipe, preset):
    cfg = make_cfg(f"preset={preset}", name=recipe)
    plain = OmegaConf.to_container(cfg, resolve=True)
    assert _composed_keys(plain) == _schema_keys(), "composed keys differ from the schema"
    typed = make_config(cfg)
    assert isinstance(typed, TrainConfig)
    assert typed.to_dict() == make_config(typed.to_dict()).to_dict()


def test_paper_preset_takes_every_override(make_cfg):
    """The issue's example: under preset=paper every schema key can be overridden."""
    cfg = make_config(make_cfg("preset=paper", "eval.keep=best_solved"))
    assert cfg.eval.keep == "best_solved"
    assert cfg.agent.actor_hidden == [400, 300] and cfg.env.num_envs == 1
    assert cfg.collector.trim is False  # a key preset/paper.yaml does not name: the schema's


def test_defaults_live_in_the_schema(make_cfg):
    """The recipe with no override is the schema's defaults (plus the recipe's own name)."""
    composed = make_config(make_cfg("export.onnx=true")).to_dict()  # make_cfg's one change
    schema = TrainConfig().to_dict()
    schema["logger"]["exp_name"] = "ddpg_siso"
    assert composed == schema
    assert (schema["loss"]["tau"], schema["optim"]["lr_after_solve"]) == (0.002, 0.1)
    assert (schema["eval"]["every_frames"], schema["env"]["epsilon"]) == (1024, 0.01)


def test_the_env_takes_every_default_the_env_section_has_from_it():
    """A benchmark that builds ``ProcessControlEnv`` directly measures the env the recipe
    trains: every ``env.*`` key the env takes has its default written once, in
    ``EnvConfig``, and the env's signature reads it from there (``ENV_DEFAULTS.<key>``,
    checked in the source: a second literal fails here even when it agrees)."""
    import ast
    import inspect
    import textwrap

    from torchrl_pc.envs import ProcessControlEnv
    from torchrl_pc.envs.config import ENV_DEFAULTS, EnvConfig

    params = inspect.signature(ProcessControlEnv.__init__).parameters
    shared = [f.name for f in dataclasses.fields(EnvConfig) if f.name in params]
    assert len(shared) >= 15, shared
    tree = ast.parse(textwrap.dedent(inspect.getsource(ProcessControlEnv.__init__)))
    args = tree.body[0].args
    defaults = dict(zip((a.arg for a in args.kwonlyargs), args.kw_defaults, strict=True))
    written = {
        k: ast.unparse(defaults[k])
        for k in shared
        if ast.unparse(defaults[k]) != f"ENV_DEFAULTS.{k}"
    }
    assert not written, f"env defaults not read from EnvConfig: {written}"
    assert all(params[k].default == getattr(ENV_DEFAULTS, k) for k in shared)


# One bad value per section (and the run-level keys), and what the message must name.
BAD = [
    ("seed=-1", "seed=-1"),
    ("plant.name=paper_machin", "plant.name='paper_machin'"),
    ("plant.gain_scale=0", "plant.gain_scale"),
    ("plant.tf={num: [1], den: [1, -0.5]}", "plant.tf"),
    ("plant.tf={num: [a], den: [1, -0.9], dt: 1.0}", "plant.tf.num=['a']: 'a' is not a finite"),
    ("plant.tf={num: [nan], den: [1, -0.9], dt: 1.0}", "plant.tf.num=[nan]: nan is not a fin"),
    ("plant.tf={num: [1], den: [0, 0], dt: 1.0}", "plant.tf.den=[0, 0]: a denominator cannot"),
    ("plant.tf={num: [], den: [1, -0.9], dt: 1.0}", "plant.tf.num=[]: must be a non-empty"),
    ("plant.tf={num: [0], den: [1, -0.9], dt: 1.0}", "plant.tf.num=[0]: all zeros"),
    ("plant.u_bounds=[0, .inf]", "plant.u_bounds=[0, '.inf']: '.inf' is not a finite number"),
    ("plant.u_bounds=[0, inf]", "plant.u_bounds=[0, inf]: inf is not a finite number"),
    ("plant.u_bounds=[0]", "plant.u_bounds=[0]: must be [low, high]"),
    ("plant.u_bounds=[5, 1]", "plant.u_bounds=[5, 1]: low must be below high"),
    ("plant.y_bounds=abc", "plant.y_bounds='abc': must be [low, high]"),
    ("plant.u_bounds=[[0, 0], [1, 1]]", "plant.u_bounds=[[0, 0], [1, 1]]: u bounds must have 1"),
    ("+plant.kwargs.tau=3", "plant.kwargs={'tau': 3}: "),
    ("env.setpoints=[20]", "env.setpoints=[20]: setpoints [[20.0]] lie outside the output"),
    ("env.setpoints=[]", "env.setpoints=[]: setpoint values must be [K]"),
    ("env.setpoints=rnage", "env.setpoints='rnage': unknown setpoint sampler kind"),
    ("env.num_envs=0", "env.num_envs=0"),
    ("env.reward=l3", "env.reward='l3'"),
    ("env.output_noise_var=-0.1", "env.output_noise_var=-0.1"),
    ("env.move_penalty=-1", "env.move_penalty=-1"),
    ("agent.actor_hidden=[]", "agent.actor_hidden"),
    ("agent.exploration=pink", "agent.exploration='pink'"),
    ("agent.sigma_end=0.5", "agent.sigma_end=0.5"),
    ("loss.gamma=1.0", "loss.gamma=1.0"),
    ("loss.target_update=sometimes", "loss.target_update='sometimes'"),
    ("optim.actor_lr=0", "optim.actor_lr=0"),
    ("optim.lr_after_solve=2", "optim.lr_after_solve=2"),
    ("replay.batch_size=0", "replay.batch_size=0"),
    ("replay.alpha=1.5", "replay.alpha=1.5"),
    ("collector.frames_per_batch=0", "collector.frames_per_batch=0"),
    ("collector.frames_per_batch=100", "env.num_envs=64"),
    ("collector.trim=true", "collector.trim needs eval.trim_gain"),
    ("eval.keep=best", "eval.keep='best'"),
    ("eval.every_frames=0", "eval.every_frames=0"),
    ("checkpoint.every_s=-1", "checkpoint.every_s=-1"),
    ("logger.backend=mlflow", "logger.backend='mlflow'"),
    ("relearn.probe_frames=0", "relearn.probe_frames=0"),
    ("relearn.model_based=true", "relearn.model_based=true needs init_from"),
    ("agent.critic_batch_norm=true", "agent.critic_batch_norm=true: batch norm acts on"),
    ("env.trip=0", "env.trip=0: must be in (0.0, inf]"),
    ("env.trip=sometimes", "env.trip='sometimes': must be null, auto or a number > 0"),
]


@pytest.mark.parametrize("override,named", BAD, ids=[b[0] for b in BAD])
def test_bad_value_fails_naming_the_key(make_cfg, tmp_path, override, named):
    cfg = make_cfg("logger.backend=none", override)
    with pytest.raises(ValueError) as err:
        train(cfg, tmp_path, progress=False)
    assert named in str(err.value)
    assert not any(tmp_path.iterdir()), "nothing may be written before the config is valid"


@pytest.mark.parametrize("override,named", BAD[::4], ids=[b[0] for b in BAD[::4]])
def test_bad_value_in_a_mapping_fails_naming_the_key(tmp_path, override, named):
    key, value = override.split("=", 1)
    mapping = OmegaConf.to_container(OmegaConf.from_dotlist([f"{key}={value}"]))
    with pytest.raises(ValueError, match=named.replace("[", r"\[").replace("(", r"\(")):
        train(mapping, tmp_path, progress=False)


@pytest.mark.parametrize(
    "mapping,named",
    [
        ({"env": {"num_env": 8}}, "unknown key env.num_env"),
        ({"replay": {"sise": 10}}, "unknown key replay.sise"),
        ({"plant": {"tf": {"num": [1], "den": [1, 0], "dtt": 1}}}, "unknown key plant.tf.dtt"),
        ({"evaluation": {}}, "unknown key evaluation"),
        ({"env": {"num_envs": "many"}}, "env.num_envs"),
    ],
)
def test_unknown_keys_and_wrong_types_in_a_mapping(tmp_path, mapping, named):
    with pytest.raises(ValueError, match=named):
        train(mapping, tmp_path, progress=False)


def test_typed_config_is_accepted_and_revalidated(tmp_path):
    cfg = TrainConfig()
    cfg.env.num_envs = 0  # edited after construction: train validates again
    with pytest.raises(ValueError, match="env.num_envs=0"):
        train(cfg, tmp_path, progress=False)


def _one_per_section():
    seen, out = set(), []
    for override, named in BAD:
        section = override.split("=")[0].split(".")[0]
        if section not in seen:
            seen.add(section)
            out.append((override, named))
    return out


CLI_BAD = [
    *_one_per_section(),
    ("env.num_envs=abc", "env.num_envs"),
    ("export.onnx=maybe", "export.onnx"),  # a bool: no check but its type
]


@pytest.mark.slow
def test_every_section_has_a_command_line_case():
    sections = {o.split("=")[0].split(".")[0] for o, _ in CLI_BAD}
    assert sections >= {f.name for f in dataclasses.fields(TrainConfig)} - {
        "resume",
        "init_from",
        "run_dir",
    }


@pytest.fixture(scope="module")
def cli_runs(tmp_path_factory):
    """The recipe's command line once per case, in this worker: its hydra main with that
    argv, its stderr and exit status captured (a process of its own would spend 8 s
    importing what this worker holds; the recipe as a process: test_training.py)."""
    import contextlib
    import io
    import runpy

    recipe = runpy.run_path(str(ROOT / "recipes" / "ddpg_siso.py"))["main"]
    argv, out = sys.argv, {}
    try:
        with contextlib.chdir(tmp_path_factory.mktemp("cli")):
            for override, _ in CLI_BAD:
                sys.argv = ["ddpg_siso.py", "logger.backend=none", override]
                err, code = io.StringIO(), 0
                with contextlib.redirect_stderr(err):
                    try:
                        recipe()
                    except SystemExit as e:
                        code = e.code
                out[override] = {"stderr": err.getvalue(), "returncode": code}
    finally:
        sys.argv = argv
    return out


@pytest.mark.slow
@pytest.mark.xdist_group("cli_runs")  # one worker, so the module's fixture runs once
@pytest.mark.parametrize("override,named", CLI_BAD, ids=[c[0] for c in CLI_BAD])
def test_recipe_command_line_names_the_bad_key(cli_runs, override, named):
    out = cli_runs[override]
    stderr = out["stderr"]
    assert named in stderr, stderr[-2000:]
    assert "Traceback" not in stderr, stderr[-2000:]
    if out["returncode"] == 2:  # the project's own check: one line, `error: <key>=<value>: ...`
        assert stderr.startswith("error: ") and stderr.strip().count("\n") == 0, stderr
    else:  # hydra's composition error (a key its schema does not have), its own one line
        assert out["returncode"] == 1, stderr[-2000:]


def test_hydra_full_error_shows_the_traceback_of_bad_input(tmp_path, monkeypatch):
    """With ``HYDRA_FULL_ERROR=1`` the recipe's hydra main lets the error out as it is
    (a process prints its traceback and exits 1), not the one line and status 2. In this
    worker: a process of its own would spend 8 s importing what this one holds."""
    import runpy
    from contextlib import chdir

    from torchrl_pc.validation import ValidationError

    recipe = runpy.run_path(str(ROOT / "recipes" / "ddpg_siso.py"))["main"]
    monkeypatch.setenv("HYDRA_FULL_ERROR", "1")
    monkeypatch.setattr(sys, "argv", ["ddpg_siso.py", "logger.backend=none", "loss.gamma=1.0"])
    with chdir(tmp_path), pytest.raises(ValidationError) as raised:
        recipe()
    assert str(raised.value) == "loss.gamma=1.0: must be in [0.0, 1.0)"


def test_a_velocity_form_actor_takes_the_auto_history(make_cfg):
    """``agent.max_move`` adds its move to u_(t-1): with ``env.observation=auto`` (the default)
    the plant decides the history, so the config lets it through and the agent finds u_(t-1)
    in the built env; with ``manual`` and no input history it is refused before the build."""
    from torchrl_pc.agents import AgentConfig, make_agent
    from torchrl_pc.plants import fopdt
    from torchrl_pc.training.builders import make_environment

    cfg = make_config(make_cfg("plant=fopdt", "agent.max_move=0.1"))
    assert cfg.env.observation == "auto" and cfg.env.history_u == 0
    env = make_environment(fopdt(), cfg.env, num_envs=2)
    assert env.history_u >= 1  # raised by the plant's order and dead time
    net = make_agent(env, AgentConfig(max_move=0.1)).actor_net
    assert net.incremental and net.u_prev_index == env.observation_layout["u_history"].start
    with pytest.raises(ValueError, match=r"agent.max_move=0.1 .* set env.history_u >= 1"):
        make_config(make_cfg("agent.max_move=0.1", "env.observation=manual"))
