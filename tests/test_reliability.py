"""A run survives a kill, a divergence and a bad path without losing work; it repeats
bit for bit under a seed."""

import json
import os
import signal
import subprocess
import sys
import time

import pytest
import torch

from torchrl_pc.training import TrainingRun, load_checkpoint, load_policy, make_config, train
from torchrl_pc.training.history import read_history
from torchrl_pc.training.run import TrainingDiverged

from conftest import ROOT

SMALL = {
    "logger": {"backend": "none"},
    "collector": {"total_frames": 3072, "init_random_frames": 512},
    "eval": {"every_frames": 1024, "stop_when_solved": False},
}


def _cfg(**sections):
    out = {k: dict(v) for k, v in SMALL.items()}
    for k, v in sections.items():
        out[k] = {**out.get(k, {}), **v} if isinstance(v, dict) else v
    return out


def _numbers(summary):
    drop = {"wall_time_s", "total_wall_time_s"}
    return {k: v for k, v in summary.items() if k not in drop}


def test_same_seed_same_numbers_other_seed_other_numbers(tmp_path):
    a = train(_cfg(), tmp_path / "a", progress=False)
    b = train(_cfg(), tmp_path / "b", progress=False)
    c = train(_cfg(seed=1), tmp_path / "c", progress=False)
    assert _numbers(a) == _numbers(b) and _numbers(a)["last_eval"] != _numbers(c)["last_eval"]
    ha, hb, hc = (read_history(tmp_path / r / "history.csv") for r in "abc")
    strip = lambda rows: [{k: v for k, v in r.items() if k != "wall_s"} for r in rows]  # noqa: E731
    assert strip(ha) == strip(hb) and len(ha) == 12
    assert strip(ha) != strip(hc)
    wa, wb, wc = (load_checkpoint(tmp_path / r)["actor"] for r in "abc")
    assert all(torch.equal(wa[k], wb[k]) for k in wa)
    assert not all(torch.equal(wa[k], wc[k]) for k in wa)


def test_periodic_checkpoints_resume_bit_exactly(tmp_path):
    """A checkpoint written mid-run (every evaluation here) resumes to the same end."""
    full = train(_cfg(checkpoint={"every_evals": 1}), tmp_path / "full", progress=False)
    part = _cfg(checkpoint={"every_evals": 1}, collector={"total_frames": 2048})
    train(part, tmp_path / "part", progress=False)
    resumed = train(
        _cfg(checkpoint={"every_evals": 1}, resume=str(tmp_path / "part")),
        tmp_path / "part",
        progress=False,
    )
    assert _numbers(full)["last_eval"] == _numbers(resumed)["last_eval"]
    assert full["total_updates"] == resumed["total_updates"]
    a, b = load_checkpoint(tmp_path / "full"), load_checkpoint(tmp_path / "part")
    assert all(torch.equal(a["actor"][k], b["actor"][k]) for k in a["actor"])
    strip = lambda rows: [{k: v for k, v in r.items() if k != "wall_s"} for r in rows]  # noqa: E731
    ha, hb = (read_history(tmp_path / r / "history.csv") for r in ("full", "part"))
    assert len(ha) == 12 and strip(ha) == strip(hb)  # the history continues where it stopped


def test_divergence_stops_at_once_and_nothing_non_finite_is_saved(tmp_path):
    run = TrainingRun(make_config(_cfg(checkpoint={"every_evals": 1})), tmp_path)
    run.collect()
    run.update(4)
    run.checkpoint()
    good = load_checkpoint(tmp_path)
    with torch.no_grad():  # inject a NaN into the critic, as an exploding update would
        next(run.agent.critic_net.parameters()).view(-1)[0] = float("nan")
    run.collect()
    with pytest.raises(TrainingDiverged) as err:
        run.update(4)
    msg = str(err.value)
    assert "update 5 " in msg and "frames 512" in msg
    assert str(tmp_path / "checkpoint.pt") in msg and "frames 256" in msg
    assert run.updates == 4  # stopped at the first bad update
    with pytest.raises(TrainingDiverged):
        run.checkpoint()  # a non-finite network never reaches a checkpoint
    after = load_checkpoint(tmp_path)
    assert all(torch.equal(good["critic"][k], after["critic"][k]) for k in good["critic"])
    run.close()


def test_an_absurd_learning_rate_is_caught_with_the_run_left_readable(tmp_path):
    cfg = _cfg(optim={"critic_lr": 1e30, "actor_lr": 1e30}, checkpoint={"every_evals": 1})
    with pytest.raises(TrainingDiverged, match="training diverged at update"):
        train(cfg, tmp_path, progress=False)
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["stop_reason"] == "diverged" and "diverged" in s["error"]
    if (tmp_path / "checkpoint.pt").exists():
        ck = load_checkpoint(tmp_path)
        assert all(torch.isfinite(v).all() for v in ck["critic"].values() if v.is_floating_point())


def test_an_exception_leaves_a_summary_naming_it(tmp_path, monkeypatch):
    calls = {"n": 0}
    original = TrainingRun.evaluate

    def failing(self):
        calls["n"] += 1
        if calls["n"] == 2:
            raise RuntimeError("the plant model server went away")
        return original(self)

    monkeypatch.setattr(TrainingRun, "evaluate", failing)
    with pytest.raises(RuntimeError, match="went away"):
        train(_cfg(checkpoint={"every_evals": 1}), tmp_path, progress=False)
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["stop_reason"] == "error" and "went away" in s["error"]
    assert s["last_checkpoint"]["frames"] == 1024  # the periodic one after evaluation 1
    assert load_checkpoint(tmp_path)["counters"]["frames"] == 1024
    assert (tmp_path / "policy.pt2").is_file() and s["policy"]["frames"] == 1024


@pytest.mark.parametrize("key", ["resume", "init_from"])
def test_bad_run_paths_are_named(tmp_path, key):
    with pytest.raises(ValueError, match=f"{key}=.*no checkpoint.pt"):
        train(_cfg(**{key: str(tmp_path / "missing")}), tmp_path / "x", progress=False)
    (tmp_path / "empty").mkdir()
    with pytest.raises(ValueError, match=f"{key}=.*no checkpoint.pt"):
        train(_cfg(**{key: str(tmp_path / "empty")}), tmp_path / "x", progress=False)
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "checkpoint.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(ValueError, match=f"{key}=.*cannot be read"):
        train(_cfg(**{key: str(bad)}), tmp_path / "x", progress=False)


def test_truncated_checkpoint_and_other_layout_are_named(tmp_path):
    train(_cfg(collector={"total_frames": 1024}), tmp_path / "run", progress=False)
    ck = (tmp_path / "run" / "checkpoint.pt").read_bytes()
    trunc = tmp_path / "trunc"
    trunc.mkdir()
    (trunc / "checkpoint.pt").write_bytes(ck[: len(ck) // 2])
    with pytest.raises(ValueError, match="resume=.*cannot be read"):
        train(_cfg(resume=str(trunc)), tmp_path / "x", progress=False)
    with pytest.raises(ValueError, match="resume=.*does not fit"):
        train(
            _cfg(resume=str(tmp_path / "run"), env={"history_u": 2}),
            tmp_path / "y",
            progress=False,
        )


def test_a_checkpoint_pins_its_observation_and_an_older_one_is_named(tmp_path):
    """The checkpoint's config records the histories its env was built with
    (``env.observation=manual``), so a resume rebuilds that env whatever ``auto`` gives in
    a later release; a checkpoint with other histories (the minimal window ``auto`` built
    before it doubled) names them and the overrides that rebuild them, which resume it."""
    sopdt, short = {"name": "sopdt"}, {"total_frames": 1024}
    train(_cfg(plant=sopdt, collector=short), tmp_path / "run", progress=False)
    env = load_checkpoint(tmp_path / "run")["config"]["env"]
    assert (env["observation"], env["history_y"], env["history_u"]) == ("manual", 2, 4)
    minimal = {"observation": "manual", "history_y": 1, "history_u": 3}
    train(_cfg(plant=sopdt, env=minimal, collector=short), tmp_path / "old", progress=False)
    named = r"1 past outputs and 3 past inputs, this run's 2 and 4.*env.history_y=1 env.history_u=3"
    with pytest.raises(ValueError, match=named):
        train(_cfg(plant=sopdt, resume=str(tmp_path / "old")), tmp_path / "x", progress=False)
    longer = {"total_frames": 2048}
    old = str(tmp_path / "old")
    s = train(
        _cfg(plant=sopdt, env=minimal, resume=old, collector=longer), tmp_path / "y", progress=False
    )
    assert s["total_frames"] == 2048 and s["eval_env"]["history_u"] == 3


def _recipe(cwd, *overrides):
    return subprocess.Popen(
        [sys.executable, str(ROOT / "recipes" / "ddpg_siso.py"), *overrides],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=cwd,
        env={**os.environ, "WANDB_MODE": "offline"},
    )


@pytest.mark.slow
def test_sigterm_then_resume_gives_the_uninterrupted_run(tmp_path):
    """A real SIGTERM to a real recipe process mid-training: it finishes the batch, writes
    its checkpoint, summary and policy, exits non-zero and says how to resume; resuming
    with the run directory alone ends where a run that was never stopped ends."""
    args = (
        "logger.backend=none",
        "eval.stop_when_solved=false",
        "collector.total_frames=12288",
        "checkpoint.every_evals=1",  # a checkpoint at each evaluation: training has begun
    )
    killed = tmp_path / "killed"
    p = _recipe(tmp_path, *args, f"run_dir={killed}")
    deadline = time.time() + 120
    while not (killed / "checkpoint.pt").exists():  # the first evaluation happened
        assert p.poll() is None and time.time() < deadline, p.communicate()[1][-3000:]
        time.sleep(0.05)
    p.send_signal(signal.SIGTERM)
    t0 = time.time()
    out, err = p.communicate(timeout=60)
    assert time.time() - t0 < 10
    assert p.returncode == 128 + signal.SIGTERM, err[-3000:]
    assert "resume=" in err and str(killed) in err
    s = json.loads((killed / "summary.json").read_text())
    assert s["stop_reason"] == "interrupted" and s["signal"] == "SIGTERM"
    assert s["total_frames"] < 12288, "the signal came too late to test an interruption"
    assert load_checkpoint(killed)["counters"]["frames"] == s["total_frames"]

    resumed = _recipe(tmp_path, f"resume={killed}")
    r_out, r_err = resumed.communicate(timeout=300)
    assert resumed.returncode == 0, r_err[-3000:]
    full = _recipe(tmp_path, *args, f"run_dir={tmp_path / 'full'}")
    f_out, f_err = full.communicate(timeout=300)
    assert full.returncode == 0, f_err[-3000:]
    a = json.loads((killed / "summary.json").read_text())
    b = json.loads((tmp_path / "full" / "summary.json").read_text())
    assert a["stop_reason"] == b["stop_reason"] == "total_frames"
    for k in ("total_frames", "total_updates", "evaluations", "last_eval", "policy"):
        assert a[k] == b[k], k
    obs = torch.rand(256, 2) * 10
    pa, pb = load_policy(killed), load_policy(tmp_path / "full")
    assert torch.equal(pa(obs), pb(obs))
