"""The ``torchrl-pc`` command and the package a user installs (torchrl_pc/cli.py,
torchrl_pc/recipes/, torchrl_pc/training/config_keys.py)."""

import dataclasses
import subprocess
import sys
import zipfile

import pytest
from omegaconf import OmegaConf
from torchrl_pc.cli import RECIPE_COMMANDS, main
from torchrl_pc.plants import PLANTS
from torchrl_pc.recipes import CONFIG_DIR
from torchrl_pc.training.config import StateSpaceConfig, TrainConfig, TransferFunctionConfig
from torchrl_pc.training.config_keys import config_keys, markdown_keys, sections
from torchrl_pc.training.sweep import SweepConfig
from torchrl_pc.validation import ValidationError

from conftest import ROOT


def _leaves(node, prefix=""):
    """Dotted leaf keys of an OmegaConf node (hydra's view of the schema)."""
    out = []
    for key in node:
        value = node[key]
        dotted = f"{prefix}{key}"
        if OmegaConf.is_dict(value) and OmegaConf.get_type(value) not in (dict, None):
            out += _leaves(value, f"{dotted}.")
        else:
            out.append(dotted)
    return out


def _schema_keys() -> list[str]:
    """Every key hydra accepts: the structured schema's leaves, the own-plant sections
    (typed ``Any`` in it so the command line can set them) and the sweep's."""
    keys = [
        k for k in _leaves(OmegaConf.structured(TrainConfig)) if k not in ("plant.tf", "plant.ss")
    ]
    for name, kind in (("plant.tf", TransferFunctionConfig), ("plant.ss", StateSpaceConfig)):
        keys += [f"{name}.{f.name}" for f in dataclasses.fields(kind)]
    keys += _leaves(OmegaConf.structured(SweepConfig), "sweep.")
    return keys


def test_keys_lists_every_key_of_the_schema_once_with_its_meaning():
    rows = config_keys()
    listed = [r.key for r in rows]
    assert sorted(listed) == sorted(_schema_keys())
    assert len(listed) == len(set(listed))
    undocumented = [r.key for r in rows if not r.description]
    assert not undocumented, f"fields without a docstring: {undocumented}"


def test_keys_give_the_schema_default_and_what_the_check_allows():
    rows = {r.key: r for r in config_keys()}
    cfg = TrainConfig()
    assert rows["env.num_envs"].default == str(cfg.env.num_envs)
    assert rows["loss.tau"].default == str(cfg.loss.tau)
    assert rows["agent.actor_hidden"].default == str(cfg.agent.actor_hidden)
    assert rows["logger.backend"].allowed == "wandb | csv | tensorboard | none"
    assert rows["replay.alpha"].allowed == "[0.0, 1.0]"
    assert rows["loss.gamma"].allowed == "[0.0, 1.0)"
    assert rows["env.max_steps"].allowed == "integer >= 1"
    assert rows["plant.name"].allowed.split(" | ") == list(PLANTS)
    assert rows["eval.sigma_after_solve"].allowed.startswith("null or ")
    assert rows["sweep.scheduler"].allowed == "none | asha"


@pytest.mark.slow
def test_keys_load_neither_torchrl_nor_tensordict():
    """The config reference reads the schema only: `torchrl-pc keys` imports none of the
    agent's libraries (torchrl, tensordict, ray), the slow part of a start."""
    code = (
        "import sys; from torchrl_pc.cli import main; main(['keys', 'agent']); "
        "print(sorted(m for m in ('torchrl', 'tensordict', 'ray') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120)  # fmt: skip
    assert out.returncode == 0, out.stderr[-2000:]
    assert "agent.actor_hidden" in out.stdout
    assert out.stdout.strip().splitlines()[-1] == "[]", out.stdout[-500:]


def test_keys_of_one_section(capsys):
    assert main(["keys", "replay"]) == 0
    out = capsys.readouterr().out
    assert "replay.batch_size = 128" in out and "env." not in out
    assert [r.key for r in config_keys("top")] == ["seed", "resume", "init_from", "run_dir"]
    assert all(r.key.startswith("plant.") for r in config_keys("plant"))
    assert "plant.family.gain" in [r.key for r in config_keys("plant")]
    with pytest.raises(ValidationError, match="unknown section 'envs'"):
        config_keys("envs")
    assert "top" in sections() and "plant.family" in sections()


def test_the_docs_config_reference_is_the_schema(tmp_path):
    """docs/config.md is `torchrl-pc keys --markdown` (regenerate it with that command)."""
    page = (ROOT / "docs" / "config.md").read_text()
    generated = markdown_keys(config_keys())
    assert generated in page, (
        "docs/config.md is stale: torchrl-pc keys --markdown > the table part of docs/config.md"
    )


def test_catalogue_lists_every_plant(capsys):
    assert main(["catalogue"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert [line.split()[0] for line in out[1:]] == list(PLANTS)
    assert "3 samples" in next(line for line in out if line.startswith("fopdt"))


def test_bad_input_is_one_line_and_status_2(monkeypatch, capsys):
    """``torchrl-pc keys nope`` (the console script and ``python -m torchrl_pc.cli`` both
    call :func:`entry_point`): one line on stderr and status 2, no traceback."""
    from torchrl_pc.cli import entry_point

    monkeypatch.setattr(sys, "argv", ["torchrl-pc", "keys", "nope"])
    with pytest.raises(SystemExit) as exit_:
        entry_point()
    assert exit_.value.code == 2
    assert capsys.readouterr().err.strip().splitlines() == [
        f"error: unknown section 'nope'; the schema has {sections()}"
    ]


def test_help_names_every_command(capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["--help"])
    assert exit_.value.code == 0
    out = capsys.readouterr().out
    for command in [*RECIPE_COMMANDS, "catalogue", "keys"]:
        assert command in out


def test_train_composes_the_packaged_config_from_any_folder(tmp_path, monkeypatch, capsys):
    """`torchrl-pc train --cfg job` from a folder outside the checkout: hydra finds the
    recipe's config inside the package (pkg://torchrl_pc.recipes.config). (The command in
    this process: a new one would spend 7 s importing what this worker holds; the command
    as a process: ``test_bad_input_is_one_line_and_status_2``.)"""
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(sys, "argv", list(sys.argv))  # main hands hydra its own sys.argv
    assert main(["train", "--cfg", "job", "plant=fopdt"]) == 0
    cfg = OmegaConf.create(capsys.readouterr().out)
    assert cfg.plant.name == "fopdt" and cfg.logger.exp_name == "ddpg_siso"
    assert list(tmp_path.iterdir()) == [], "hydra writes nothing of its own"


@pytest.mark.slow
def test_the_wheel_holds_the_recipes_their_configs_and_the_command(tmp_path):
    """The built wheel (no build isolation: the environment's setuptools) carries every
    config file, the recipe modules, py.typed and the ``torchrl-pc`` console script."""
    proc = subprocess.run(
        [sys.executable, "-m", "build", "--wheel", "--no-isolation", "--outdir", str(tmp_path),
         str(ROOT)],
        capture_output=True, text=True, timeout=600, cwd=tmp_path,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-2000:]
    (wheel,) = tmp_path.glob("torchrl_pc-*.whl")
    names = set(zipfile.ZipFile(wheel).namelist())
    configs = {
        f"torchrl_pc/recipes/config/{p.relative_to(CONFIG_DIR).as_posix()}"
        for p in CONFIG_DIR.rglob("*.yaml")
    }
    assert configs and configs <= names
    recipes = {f"torchrl_pc/recipes/{m.rsplit('.', 1)[1]}.py" for m, _ in RECIPE_COMMANDS.values()}
    assert recipes <= names and "torchrl_pc/py.typed" in names
    (entry_points,) = [n for n in names if n.endswith("entry_points.txt")]
    text = zipfile.ZipFile(wheel).read(entry_points).decode()
    assert "torchrl-pc = torchrl_pc.cli:entry_point" in text
