"""Sweeps on Ray Tune (recipes/sweep.py, torchrl_pc/training/sweep.py)."""

import csv
import shutil
import json
import math
import subprocess
import sys
from pathlib import Path

import pytest
from omegaconf import OmegaConf

from torchrl_pc.training.config import make_config
from torchrl_pc.training.sweep import make_arms, make_sweep_config, make_trials

from conftest import CONFIG_DIR, ROOT

TINY = ["logger.backend=none", "collector.total_frames=2048", "eval.every_frames=1024",
        "export.onnx=false"]  # fmt: skip


def test_grid_arms_cross_variants_with_params_and_seeds(tmp_path):
    cfg = make_sweep_config(
        {
            "variants": {"defaults": [], "uniform": ["replay.prioritized=false"]},
            "params": {"loss.tau": [0.001, 0.01], "agent.actor_hidden": [[32, 32]]},
            "seeds": [3, 4],
        }
    )
    arms = make_arms(cfg)
    assert [a.name for a in arms] == [
        "defaults loss.tau=0.001,agent.actor_hidden=[32,32]",
        "defaults loss.tau=0.01,agent.actor_hidden=[32,32]",
        "uniform loss.tau=0.001,agent.actor_hidden=[32,32]",
        "uniform loss.tau=0.01,agent.actor_hidden=[32,32]",
    ]
    trials = make_trials(cfg, config_dir=CONFIG_DIR, out_dir=tmp_path)
    assert len(trials) == 8 and [t["seed"] for t in trials[:2]] == [3, 4]
    c = make_config(trials[7]["config"])  # the composed config is the recipe's plus the arm
    assert (c.seed, c.loss.tau, c.replay.prioritized, c.agent.actor_hidden) == (
        4,
        0.01,
        False,
        [32, 32],
    )
    assert c.run_dir.startswith(str(tmp_path.resolve() / "trials"))


def test_random_search_is_seeded_and_stays_in_range():
    spec = {"loss.tau": {"low": 1e-4, "high": 1e-2, "log": True},
            "env.num_envs": {"low": 8, "high": 64, "integer": True},
            "agent.exploration": ["ou", "gaussian"]}  # fmt: skip
    draw = lambda seed: [
        a.values
        for a in make_arms(
            make_sweep_config(
                {"search": "random", "num_samples": 20, "search_seed": seed, "params": spec}
            )
        )
    ]
    a, b, other = draw(0), draw(0), draw(1)
    assert a == b and a != other
    assert all(1e-4 <= p["loss.tau"] <= 1e-2 for p in a)
    assert all(isinstance(p["env.num_envs"], int) and 8 <= p["env.num_envs"] <= 64 for p in a)
    assert {p["agent.exploration"] for p in a} == {"ou", "gaussian"}
    # log-uniform: about half the draws below the geometric middle 1e-3
    assert 4 <= sum(p["loss.tau"] < 1e-3 for p in a) <= 16


@pytest.mark.parametrize(
    "bad, message",
    [
        ({"search": "grd"}, "sweep.search='grd'"),
        ({"seeds": []}, "sweep.seeds"),
        ({"metric": "mean_iae"}, "sweep.metric='mean_iae'"),
        (
            {"params": {"loss.tau": {"low": 0.1, "high": 0.01}}, "search": "random"},
            "sweep.params.loss.tau",
        ),
        ({"params": {"loss.tau": []}}, "sweep.params.loss.tau: an empty list"),
        ({"variants": {"x": "replay.prioritized=false"}}, "sweep.variants.x"),
        ({"adress": "auto"}, "unknown key sweep.adress"),
    ],
)
def test_bad_sweep_configs_name_the_key(bad, message):
    with pytest.raises(ValueError, match=message.replace("[", r"\[").replace("(", r"\(")):
        make_sweep_config(bad)


def test_a_bad_recipe_key_fails_before_ray_starts(tmp_path):
    cfg = make_sweep_config({"params": {"loss.taux": [0.1]}})
    with pytest.raises(ValueError, match="loss.taux"):
        make_trials(cfg, config_dir=CONFIG_DIR, out_dir=tmp_path)
    cfg = make_sweep_config({"params": {"loss.tau": [2.0]}})
    with pytest.raises(ValueError, match="loss.tau"):
        make_trials(cfg, config_dir=CONFIG_DIR, out_dir=tmp_path)


def test_wandb_runs_join_the_group_the_sweep_names(tmp_path, monkeypatch):
    """A trial's logger (wandb, offline) belongs to the sweep's group."""
    pytest.importorskip("wandb")
    from torchrl_pc.training.config import LoggerConfig
    from torchrl_pc.training.logging import make_logger

    monkeypatch.chdir(tmp_path)
    logger = make_logger(LoggerConfig(group="ablations", exp_name="trial-0"), tmp_path)
    try:
        assert logger.experiment.group == "ablations"
    finally:
        logger.experiment.finish()


@pytest.mark.slow
@pytest.mark.xdist_group("ray")  # one Ray at a time: this test stops every Ray process
def test_a_two_trial_sweep_runs_on_an_existing_ray_cluster_and_writes_its_tables(tmp_path):
    """`sweep.address=...`: a head node started apart (`ray start --head`), the recipe's
    sweep on it with ASHA, its tables and best config written, a trial in a reused worker
    giving the numbers of the same run alone. (A sweep without an address starts a Ray of
    its own even where RAY_ADDRESS names a cluster: the ablation notebook's test.)"""
    pytest.importorskip("ray.tune")
    ray_bin = str(ROOT / ".venv" / "bin" / "ray")
    ray_bin = ray_bin if Path(ray_bin).exists() else shutil.which("ray")
    port = "6399"
    start = subprocess.run(
        [ray_bin, "start", "--head", f"--port={port}", "--num-cpus=2",
         "--include-dashboard=false", "--disable-usage-stats"],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert start.returncode == 0, start.stderr[-2000:]
    try:
        out = tmp_path / "sweep"
        cmd = [
            sys.executable, str(ROOT / "recipes" / "sweep.py"),
            "sweep.params={agent.exploration: [ou, gaussian]}", "sweep.seeds=[0]",
            "sweep.overrides=[" + ",".join(f'"{o}"' for o in TINY) + "]",
            "sweep.scheduler=asha", "sweep.grace_frames=1024", "sweep.verbose=0",
            "sweep.name=test-sweep", f"sweep.address=127.0.0.1:{port}", f"sweep.out_dir={out}",
            "sweep.max_concurrent=1",  # one after the other: the second reuses the first's worker
        ]  # fmt: skip
        proc = subprocess.run(cmd, cwd=tmp_path, capture_output=True, text=True, timeout=600)
        assert proc.returncode == 0, proc.stderr[-3000:]
    finally:
        subprocess.run([ray_bin, "stop", "--force"], capture_output=True, timeout=120)
    rows = list(csv.DictReader(open(out / "results.csv")))
    assert [r["arm"] for r in rows] == ["agent.exploration=ou", "agent.exploration=gaussian"]
    assert all(r["error"] == "" for r in rows)
    curves = list(csv.DictReader(open(out / "curves.csv")))
    for r in rows:
        mine = [c for c in curves if c["trial"] == r["trial"]]
        assert [int(c["frames"]) for c in mine][:1] == [1024]  # reported at every evaluation
        if r["stopped_early"] == "False":  # ran its budget: the run's own summary agrees
            summary = json.loads(open(f"{r['run_dir']}/summary.json").read())
            assert int(r["total_frames"]) == summary["total_frames"] == 2048
            assert math.isclose(float(r["final_iae"]), summary["last_eval"]["mean_iae"])
            assert math.isclose(float(mine[-1]["eval_mean_iae"]), float(r["final_iae"]))
    # a trial in a reused worker gives the numbers of the same run alone, in a fresh process
    from torchrl_pc.training import train

    second = rows[1]
    alone = OmegaConf.to_container(OmegaConf.load(Path(second["run_dir"]) / "config.yaml"))
    alone["collector"]["total_frames"] = 1024
    train(alone, tmp_path / "alone", progress=False)
    first_eval = next(c for c in curves if c["trial"] == second["trial"])
    history = list(csv.DictReader(open(tmp_path / "alone" / "history.csv")))
    assert float(history[-1]["eval_mean_iae"]) == float(first_eval["eval_mean_iae"])
    best = OmegaConf.to_container(OmegaConf.load(out / "best_config.yaml"))
    assert best["arm"] in {r["arm"] for r in rows}
    assert make_config(best["config"]).agent.exploration == best["arm"].split("=")[1]
    assert best["config"]["logger"]["group"] == "test-sweep"
