"""A run survives a kill, a divergence and a bad path without losing work; it repeats
bit for bit under a seed."""

import json
import os
import re
import signal
import subprocess
import sys
import time

import pytest
import torch

from torchrl_pc.deploy import Controller
from torchrl_pc.training import (
    TrainingRun,
    compose_recipe,
    load_checkpoint,
    load_policy,
    make_config,
    train,
)
from torchrl_pc.training.history import read_history
from torchrl_pc.training.run import TrainingDiverged
from torchrl_pc.training.run_dir import OWNER_FILE, RunDirectoryBusy
from torchrl_pc.training.resume import resumed_config

from conftest import ROOT

SMALL = {  # no ONNX files (about 2 s a run) but where a test asks for them
    "logger": {"backend": "none"},
    "export": {"onnx": False},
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


@pytest.mark.slow
def test_same_seed_same_numbers_other_seed_other_numbers(tmp_path):
    """The same seed, the same run; and what a run exports (``export.onnx``) is no part of
    what it learns: ``b`` writes ``policy.pt2`` alone, the same policy as ``a``'s."""
    a = train(_cfg(export={"onnx": True}), tmp_path / "a", progress=False)
    b = train(_cfg(), tmp_path / "b", progress=False)
    c = train(_cfg(seed=1), tmp_path / "c", progress=False)
    assert {"onnx": a["policy"].pop("onnx"), "controller": a["policy"].pop("controller")} == {
        "onnx": "policy.onnx",
        "controller": "controller.onnx",
    }
    assert b["policy"].pop("onnx") is None and b["policy"].pop("controller") is None
    assert _numbers(a) == _numbers(b) and _numbers(a)["last_eval"] != _numbers(c)["last_eval"]
    assert (tmp_path / "a" / "controller.onnx").is_file()
    assert not any((tmp_path / "b" / f).exists() for f in ("policy.onnx", "controller.onnx"))
    obs = torch.rand(64, 2) * 12
    assert torch.equal(load_policy(tmp_path / "a")(obs), load_policy(tmp_path / "b")(obs))
    with pytest.raises(ValueError, match=r"controller.onnx: not written.*export.onnx=false"):
        Controller.load(tmp_path / "b")
    ha, hb, hc = (read_history(tmp_path / r / "history.csv") for r in "abc")
    strip = lambda rows: [{k: v for k, v in r.items() if k != "wall_s"} for r in rows]  # noqa: E731
    assert strip(ha) == strip(hb) and len(ha) == 12
    assert strip(ha) != strip(hc)
    wa, wb, wc = (load_checkpoint(tmp_path / r)["actor"] for r in "abc")
    assert all(torch.equal(wa[k], wb[k]) for k in wa)
    assert not all(torch.equal(wa[k], wc[k]) for k in wa)


@pytest.mark.slow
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
        train(_cfg(resume=str(trunc)), trunc, progress=False)
    other = {"observation": "manual", "history_u": 2}
    with pytest.raises(ValueError, match="init_from=.*does not fit"):
        train(_cfg(init_from=str(tmp_path / "run"), env=other), tmp_path / "y", progress=False)
    assert not (tmp_path / "y").exists()  # a failed start leaves no directory behind


@pytest.mark.slow
def test_a_checkpoint_pins_its_observation_and_an_older_one_resumes(tmp_path):
    """The checkpoint's config records the histories its env was built with
    (``env.observation=manual``), so a resume rebuilds that env whatever ``auto`` gives in
    a later release; a checkpoint from before that (its config says ``auto``) resumes with
    the histories its env state holds (and one from before ``env.reward_units`` with eq (1)
    in the output's units, as it was trained), and ``init_from`` such a run names them and
    the overrides that rebuild them."""
    sopdt, short = {"name": "sopdt"}, {"total_frames": 1024}
    train(_cfg(plant=sopdt, collector=short), tmp_path / "run", progress=False)
    env = load_checkpoint(tmp_path / "run")["config"]["env"]
    assert (env["observation"], env["history_y"], env["history_u"]) == ("manual", 2, 4)
    assert env["reward_units"] == "box"
    minimal = {"observation": "manual", "history_y": 1, "history_u": 3}
    old = tmp_path / "old"
    train(_cfg(plant=sopdt, env=minimal, collector=short), old, progress=False)
    ck = load_checkpoint(old)  # as an older release wrote it: `auto`, the minimal window
    ck["config"]["env"].update(observation="auto", history_y=0, history_u=0)
    del ck["config"]["env"]["reward_units"]  # before the key: eq (1) in the output's units
    torch.save(ck, old / "checkpoint.pt")
    s = train(_cfg(plant=sopdt, resume=str(old), collector={"total_frames": 2048}), old,
              progress=False)  # fmt: skip
    assert s["total_frames"] == 2048 and s["eval_env"]["history_u"] == 3
    assert s["eval_env"]["reward_units"] == "output"
    named = r"1 past outputs and 3 past inputs, this run's 2 and 4.*env.history_y=1 env.history_u=3"
    with pytest.raises(ValueError, match=named):
        train(_cfg(plant=sopdt, init_from=str(old)), tmp_path / "x", progress=False)


def _recipe(cwd, *overrides):
    return subprocess.Popen(
        [sys.executable, str(ROOT / "recipes" / "ddpg_siso.py"), *overrides],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=cwd,
        env={**os.environ, "WANDB_MODE": "offline"},
    )


def _checkpoint_file(run_dir):
    """What tells one ``run_dir/checkpoint.pt`` from the next (each replaces the last by a
    rename: a new inode), None while there is none."""
    try:
        st = os.stat(run_dir / "checkpoint.pt")
    except FileNotFoundError:
        return None
    return st.st_ino, st.st_mtime_ns


def _wait_for_checkpoint(proc, run_dir, timeout=120):
    """Until the recipe process ``proc`` has written a ``run_dir/checkpoint.pt`` of its own
    (a new one where the directory held one; it must keep running meanwhile)."""
    before = _checkpoint_file(run_dir)
    deadline = time.time() + timeout
    while _checkpoint_file(run_dir) in (None, before):
        assert proc.poll() is None and time.time() < deadline, proc.communicate()[1][-3000:]
        time.sleep(0.05)


@pytest.mark.slow
def test_sigterm_then_sigint_to_its_resume_gives_the_uninterrupted_run(tmp_path):
    """A real SIGTERM to a real recipe process mid-training: it finishes the batch, writes
    its checkpoint, summary and policy, exits non-zero and says how to resume. The resume
    (the recipe with the run directory alone) gets Ctrl-C (SIGINT) mid-training: it saves,
    exits 130 and says how to resume again. Resumed once more, the run ends where a run
    that was never stopped ends."""
    args = (
        "logger.backend=none",
        "eval.stop_when_solved=false",
        "collector.total_frames=6144",
        "checkpoint.every_evals=1",  # a checkpoint at each evaluation: training has begun
        "export.onnx=false",
    )
    killed = tmp_path / "killed"
    p = _recipe(tmp_path, *args, f"run_dir={killed}")
    _wait_for_checkpoint(p, killed)  # the first evaluation happened
    p.send_signal(signal.SIGTERM)
    t0 = time.time()
    out, err = p.communicate(timeout=60)
    # it stops at the batch it is in, then checkpoints and exports: well before the total,
    # but 10-18 s on a loaded 2-core machine with the ONNX files (measured)
    assert time.time() - t0 < 45
    assert p.returncode == 128 + signal.SIGTERM, err[-3000:]
    assert "resume=" in err and str(killed) in err
    s = json.loads((killed / "summary.json").read_text())
    assert s["stop_reason"] == "interrupted" and s["signal"] == "SIGTERM"
    assert s["total_frames"] < 6144, "the signal came too late to test an interruption"
    assert load_checkpoint(killed)["counters"]["frames"] == s["total_frames"]
    stopped = s["total_frames"]

    resumed = _recipe(tmp_path, f"resume={killed}")
    _wait_for_checkpoint(resumed, killed)  # the resume's own first checkpoint
    resumed.send_signal(signal.SIGINT)
    _, r_err = resumed.communicate(timeout=60)
    assert resumed.returncode == 128 + signal.SIGINT, r_err[-3000:]
    s = json.loads((killed / "summary.json").read_text())
    assert s["stop_reason"] == "interrupted" and s["signal"] == "SIGINT"
    assert f"resume={killed}" in r_err
    assert stopped < s["total_frames"] < 6144, "the signal came too late to test an interruption"
    # the resume the message names, in this process (the recipe's `resume=` ran above; a
    # new process would spend 7 s importing what this one holds)
    train(resumed_config(killed), killed, progress=False)
    assert not list(tmp_path.glob("outputs")), "hydra writes nothing of its own"
    # the run never stopped, from the same command line's config (in this process: the
    # recipe trains the config it composes)
    train(compose_recipe("ddpg_siso", args), tmp_path / "full", progress=False)
    a = json.loads((killed / "summary.json").read_text())
    b = json.loads((tmp_path / "full" / "summary.json").read_text())
    assert a["stop_reason"] == b["stop_reason"] == "total_frames"
    for k in ("total_frames", "total_updates", "evaluations", "last_eval", "policy"):
        assert a[k] == b[k], k
    obs = torch.rand(256, 2) * 10
    pa, pb = load_policy(killed), load_policy(tmp_path / "full")
    assert torch.equal(pa(obs), pb(obs))


# ---------------------------------------------------------------- the run directory
def _files(path):
    return {p.name: p.read_bytes() for p in path.iterdir() if p.is_file()}


def test_a_run_directory_belongs_to_one_run(tmp_path):
    """A second run into a held directory is refused naming the holder; a new run never
    overwrites a finished one; released, the directory is free again."""
    holder = TrainingRun(make_config(_cfg()), tmp_path / "d")
    busy = rf"run_dir=.*another run holds it \(pid {os.getpid()}"
    with pytest.raises(RunDirectoryBusy, match=busy):
        train(_cfg(), tmp_path / "d", progress=False)
    holder.close()
    assert not (tmp_path / "d" / OWNER_FILE).exists()
    train(_cfg(collector={"total_frames": 1024}), tmp_path / "d", progress=False)
    before = _files(tmp_path / "d")
    with pytest.raises(ValueError, match=r"holds a run already \(checkpoint.pt, summary.json\)"):
        train(_cfg(), tmp_path / "d", progress=False)
    assert _files(tmp_path / "d") == before


@pytest.mark.slow
def test_a_copied_run_resumes_where_it_now_is(tmp_path):
    """``resume=<copy>`` continues the copy, in the copy (the recipe's run directory is the
    resumed one, whatever run_dir its checkpoint recorded); the original is untouched."""
    import shutil

    train(_cfg(collector={"total_frames": 1024}), tmp_path / "a", progress=False)
    shutil.copytree(tmp_path / "a", tmp_path / "b")
    original = _files(tmp_path / "a")
    assert resumed_config(str(tmp_path / "b")).run_dir == str(tmp_path / "b")
    s = train(_cfg(resume=str(tmp_path / "b")), tmp_path / "b", progress=False)
    assert s["total_frames"] == 3072
    assert load_checkpoint(tmp_path / "b")["counters"]["frames"] == 3072
    assert _files(tmp_path / "a") == original
    with pytest.raises(ValueError, match="run_dir=.*a resume continues the run in its own dir"):
        train(_cfg(resume=str(tmp_path / "a")), tmp_path / "c", progress=False)
    assert not (tmp_path / "c").exists()


@pytest.mark.parametrize(
    "change,named",
    [
        ({"plant": {"gain_scale": 2.0}}, "plant.gain_scale=2.0 (the run's: 1.0)"),
        ({"plant": {"name": "fopdt"}}, "plant.name='fopdt' (the run's: 'paper_machine')"),
        ({"optim": {"actor_lr": 1e6}}, "optim.actor_lr=1000000.0"),
        ({"seed": 3}, "seed=3 (the run's: 0)"),
    ],
    ids=["gain_scale", "plant", "actor_lr", "seed"],
)
def test_a_resume_refuses_what_it_may_not_change(tmp_path, change, named):
    train(_cfg(collector={"total_frames": 1024}), tmp_path, progress=False)
    before = _files(tmp_path)
    refused = re.escape(named) + ".*cannot change on a resume.*init_from="
    with pytest.raises(ValueError, match=refused):
        train(_cfg(resume=str(tmp_path), **change), tmp_path, progress=False)
    assert _files(tmp_path) == before


def test_the_recipe_resumes_with_only_the_keys_it_states(make_cfg, tmp_path):
    """The recipe's command line on a resume: group choices and other keys are refused by
    name; the frame budget and the logger may change; the run stays in its directory."""
    from torchrl_pc.training.recipe import resume_changes

    train(_cfg(collector={"total_frames": 1024}), tmp_path / "r", progress=False)
    r = f"resume={tmp_path / 'r'}"
    for bad in ("plant=fopdt", "preset=robust", "~eval.trim_gain"):
        with pytest.raises(ValueError, match=re.escape(bad) + ": a resume keeps the run's config"):
            resume_changes(make_cfg(r), [r, bad])
    ok = [r, "collector.total_frames=4096", "logger.backend=csv"]
    cfg = resumed_config(tmp_path / "r", resume_changes(make_cfg(*ok), ok))
    assert (cfg.collector.total_frames, cfg.logger.backend) == (4096, "csv")
    assert cfg.run_dir == str(tmp_path / "r") and cfg.collector.init_random_frames == 512
    bad = [r, "plant.tf={num: [0.1], den: [1, -0.9], dt: 1.0}", "plant.u_bounds=[0, 10]",
           "plant.y_bounds=[0, 10]"]  # fmt: skip
    with pytest.raises(ValueError, match=r"plant.tf=\{'num'.*cannot change on a resume"):
        resumed_config(tmp_path / "r", resume_changes(make_cfg(*bad), bad))


def test_a_total_already_reached_says_so_and_returns_the_summary(tmp_path):
    train(_cfg(collector={"total_frames": 1024}), tmp_path, progress=False)
    before = _files(tmp_path)
    with pytest.warns(UserWarning, match="total_frames=512: .*collected 1024 frames already"):
        s = train(_cfg(resume=str(tmp_path), collector={"total_frames": 512}), tmp_path,
                  progress=False)  # fmt: skip
    assert s == json.loads(before["summary.json"]) and _files(tmp_path) == before


def test_a_total_below_one_batch_is_named(tmp_path):
    with pytest.warns(UserWarning, match="total_frames=100 is less than one batch of .*=256"):
        s = train(_cfg(collector={"total_frames": 100}), tmp_path, progress=False)
    assert s["total_frames"] == 256


@pytest.mark.slow
def test_no_temporary_file_outlives_a_run_or_its_resume(tmp_path):
    onnx = {"onnx": True}  # the ONNX files are written atomically too
    train(_cfg(collector={"total_frames": 1024}, export=onnx), tmp_path, progress=False)
    train(_cfg(resume=str(tmp_path), collector={"total_frames": 2048}, export=onnx), tmp_path,
          progress=False)  # fmt: skip
    left = sorted(p.name for p in tmp_path.iterdir())
    assert left == sorted([".lock", "checkpoint.pt", "config.yaml", "controller.onnx",
                           "history.csv", "policy.onnx", "policy.pt2", "response.png",
                           "summary.json"]), left  # fmt: skip


def test_bad_run_directories_are_named(tmp_path):
    (tmp_path / "file").write_text("")
    with pytest.raises(ValueError, match="run_dir=.*file: is a file, not a directory"):
        train(_cfg(), tmp_path / "file", progress=False)
    with pytest.raises(ValueError, match="run_dir=.*file/run: cannot be created"):
        train(_cfg(), tmp_path / "file" / "run", progress=False)
    if os.geteuid() != 0:  # root writes anywhere
        ro = tmp_path / "ro"
        ro.mkdir(mode=0o555)
        with pytest.raises(ValueError, match="run_dir=.*ro: is not writable"):
            train(_cfg(), ro, progress=False)


def test_a_failed_start_leaves_no_directory(tmp_path):
    """A bad plant (setpoints outside its box) and a checkpoint that does not fit are named;
    neither leaves the run directory it would have created."""
    with pytest.raises(ValueError, match=r"env.setpoints=\[20\]"):
        train(_cfg(env={"setpoints": [20]}), tmp_path / "a", progress=False)
    train(_cfg(collector={"total_frames": 1024}), tmp_path / "src", progress=False)
    misfit = {"observation": "manual", "history_u": 2}
    with pytest.raises(ValueError, match="init_from=.*does not fit"):
        train(_cfg(init_from=str(tmp_path / "src"), env=misfit), tmp_path / "b", progress=False)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["src"]


_SLOW_WRITE = """
import sys, time
import torch
from torchrl_pc.atomic import atomic_save
from torchrl_pc.training.checkpoint import load_checkpoint

path = sys.argv[1]
state = load_checkpoint(path)
state["counters"]["frames"] = -1  # a checkpoint that must never land

def slow(obj, tmp):  # half a checkpoint on disk, then the kill
    torch.save(obj, tmp)
    with open(tmp, "r+b") as f:
        f.truncate(f.seek(0, 2) // 2)
    print("writing", flush=True)
    time.sleep(120)

atomic_save(state, path, saver=slow)
"""


@pytest.mark.slow
def test_sigkill_mid_checkpoint_loses_nothing(tmp_path):
    """A process killed (SIGKILL) while writing checkpoint.pt leaves the last checkpoint
    whole; the resume takes the directory over and removes the unfinished write."""
    train(_cfg(collector={"total_frames": 1024}), tmp_path, progress=False)
    ck = tmp_path / "checkpoint.pt"
    before = ck.read_bytes()
    p = subprocess.Popen([sys.executable, "-c", _SLOW_WRITE, str(ck)], stdout=subprocess.PIPE,
                         text=True)  # fmt: skip
    assert p.stdout.readline().strip() == "writing"
    p.kill()
    p.wait(timeout=30)
    assert ck.read_bytes() == before
    assert [q.name for q in tmp_path.glob(".checkpoint.pt.*.tmp.pt")], "the unfinished write"
    s = train(_cfg(resume=str(tmp_path), collector={"total_frames": 2048}), tmp_path,
              progress=False)  # fmt: skip
    assert s["total_frames"] == 2048 and not list(tmp_path.glob(".*.tmp*"))


@pytest.mark.slow
def test_a_recipe_s_run_dir_refuses_a_second_run_and_a_killed_holder_is_taken_over(tmp_path):
    """A real recipe process holds its run_dir: a second run into it (this process, the
    same command line's config) is refused naming the first's pid; SIGKILL the first, and
    a resume takes its directory over, saying whose it was. (The second run in this
    process: the lock is between processes either way, and a second recipe process would
    spend 7 s importing what this one holds.)"""
    d = tmp_path / "run"
    args = ("logger.backend=none", "eval.stop_when_solved=false", "checkpoint.every_evals=1",
            "export.onnx=false")  # fmt: skip
    first = _recipe(tmp_path, *args, "collector.total_frames=400000", f"run_dir={d}")
    _wait_for_checkpoint(first, d)
    second = compose_recipe("ddpg_siso", [*args, "collector.total_frames=2048", f"run_dir={d}"])
    with pytest.raises(RunDirectoryBusy, match=rf"another run holds it \(pid {first.pid}"):
        train(second, d, progress=False)
    assert first.poll() is None, "the refused run must leave the holder running"
    first.send_signal(signal.SIGKILL)
    first.communicate(timeout=30)
    done = load_checkpoint(d)["counters"]["frames"]
    # the resume, in this process (a recipe's `resume=` after a signal: the SIGTERM test; a
    # new process would spend 7 s importing what this one holds)
    taking_over = f"taking over from a run that ended without releasing it \\(pid {first.pid}"
    with pytest.warns(UserWarning, match=taking_over):
        train(resumed_config(d, {"collector": {"total_frames": done + 1024}}), d, progress=False)
    assert json.loads((d / "summary.json").read_text())["total_frames"] == done + 1024
    assert not (d / OWNER_FILE).exists()


@pytest.mark.slow
def test_evaluate_names_a_bad_run_and_takes_one_scenario(tmp_path):
    from torchrl_pc.evaluation.report import evaluate_run

    (tmp_path / "file").write_text("")
    (tmp_path / "empty").mkdir()
    for path, named in [
        ("missing", "missing: no such directory"),
        ("file", "file: is a file, not a run directory"),
        ("empty", "empty: has no summary.json"),
    ]:
        with pytest.raises(ValueError, match=f"run_dir=.*{named}"):
            evaluate_run(tmp_path / path)
    assert not (tmp_path / "missing").exists()
    run = tmp_path / "run"
    train(_cfg(collector={"total_frames": 1024}), run, progress=False)
    with pytest.raises(ValueError, match=r"scenarios=\['nomnal'\]: \['nomnal'\] are not"):
        evaluate_run(run, scenarios=["nomnal"])
    assert not (run / "report").exists()
    assert set(evaluate_run(run, scenarios="nominal")) == {"nominal"}  # one name, not letters
    # one evaluation writes a report at a time: another process holding it is named ...
    hold = subprocess.Popen(
        [sys.executable, "-c", "import filelock, sys, time; "
         f"lock = filelock.FileLock({str(run / 'report' / '.lock')!r}); lock.acquire(); "
         "print('held', flush=True); time.sleep(120)"],
        stdout=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        assert hold.stdout.readline().strip() == "held"
        with pytest.raises(ValueError, match="another evaluation is writing its report"):
            evaluate_run(run, scenarios="nominal")
    finally:
        hold.kill()
        hold.wait()
    assert set(evaluate_run(run, scenarios="nominal")) == {"nominal"}  # ... and dies with it
