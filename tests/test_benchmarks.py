"""Smoke runs of the benchmark scripts on tiny budgets: each runs and prints its table."""

import importlib.util
import json
import runpy
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from conftest import ROOT


@pytest.fixture
def _bench(capfd, monkeypatch):
    """Run ``benchmarks/<script> args`` in this process as ``python benchmarks/<script>
    args`` would (``__main__``, its folder on the path, ``sys.argv``), returning its exit
    status and what it and its child processes wrote: a new process would spend about 7 s
    of CPU importing torch, torchrl and python-control again, which this worker holds."""
    monkeypatch.syspath_prepend(str(ROOT / "benchmarks"))

    def run(script, *args) -> subprocess.CompletedProcess:
        path = ROOT / "benchmarks" / script
        argv = [str(path), *map(str, args)]
        monkeypatch.setattr(sys, "argv", argv)
        capfd.readouterr()
        code = 0
        try:
            runpy.run_path(str(path), run_name="__main__")
        except SystemExit as stop:
            code = stop.code if isinstance(stop.code, int) else int(stop.code is not None)
        out, err = capfd.readouterr()
        return subprocess.CompletedProcess(argv, code, out, err)

    return run


@pytest.mark.slow
def test_catalogue_benchmark_runs(tmp_path, _bench):
    out = _bench(
        "catalogue.py",
        "--plants",
        "delay_dominant",
        "--seeds",
        "0",
        "--frames",
        "1024",
        "--max-wall",
        "20",
        "--out",
        str(tmp_path),
        "--results",
        str(tmp_path / "r.json"),
    )
    assert out.returncode == 0, out.stderr[-3000:]
    assert "| delay_dominant | " in out.stdout and "x MPC" in out.stdout
    assert "Against the best baseline of each scenario" in out.stdout
    assert (tmp_path / "delay_dominant_s0" / "policy.onnx").is_file()
    tables = json.loads((tmp_path / "r.json").read_text())["tables"]
    row = tables["plants"]["rows"][0]
    assert row[0] == "delay_dominant" and "| " + " | ".join(row) + " |" in out.stdout
    assert tables["best"]["rows"][0][0] == "delay_dominant"


@pytest.mark.slow
def test_soak_benchmark_runs(tmp_path, _bench):
    out = _bench(
        "soak.py",
        "--minutes",
        "0.1",
        "--every",
        "2",
        "--replay-size",
        "2048",
        "--out",
        str(tmp_path / "run"),
        "--results",
        str(tmp_path / "r.json"),
    )
    assert out.returncode == 0, out.stderr[-3000:]
    assert "every checkpoint loadable: True" in out.stdout
    tables = json.loads((tmp_path / "r.json").read_text())["tables"]
    ((run, frames, _, loadable),) = tables["soak"]["rows"]
    samples = tables["samples"]["rows"]
    checked = [r for r in samples if r[4] is not None]  # a checkpoint existed at the sample
    assert checked and all(r[4] for r in checked)
    assert loadable == f"{len(checked)} of {len(checked)}"
    assert f"final checkpoint: {frames.replace(',', '')} frames" in out.stdout


def test_soak_reads_an_exited_unreaped_trainee_as_ended(monkeypatch):
    """The trainee can end between ``poll()`` and the memory read (CI, stop 38): a zombie
    keeps its ``/proc`` entry without a ``VmRSS`` line, which is an end, not an error."""
    import os
    import time

    monkeypatch.syspath_prepend(str(ROOT / "benchmarks"))
    from soak import rss_mb  # benchmarks/soak.py

    assert rss_mb(os.getpid()) > 1.0
    child = subprocess.Popen([sys.executable, "-c", "pass"])
    status = f"/proc/{child.pid}/status"
    deadline = time.time() + 30
    while "State:\tZ" not in open(status).read():  # exited, not reaped: no poll() yet
        assert time.time() < deadline, "the child did not exit"
        time.sleep(0.05)
    assert rss_mb(child.pid) is None
    child.wait()
    assert rss_mb(child.pid) is None  # reaped: no /proc entry at all


@pytest.mark.slow
def test_update_cost_benchmark_runs(tmp_path, _bench):
    out = _bench("update_cost.py", "--updates", "3", "--repeats", "1", "--batch", "32",
                 "--results", str(tmp_path / "r.json"))  # fmt: skip
    assert out.returncode == 0, out.stderr[-3000:]
    for name in ("fast 64-64", "paper 400-300 + BN"):
        assert name in out.stdout
    assert out.stdout.count("x") >= 4  # both ratios on both rows
    rows = json.loads((tmp_path / "r.json").read_text())["tables"]["updates"]["rows"]
    assert [r[0] for r in rows] == ["fast 64-64", "paper 400-300 + BN"]
    assert all(r[2] in out.stdout and r[6].endswith("x") for r in rows)


@pytest.mark.slow
def test_compare_pcgym_benchmark_runs(tmp_path, _bench):
    """Runs with or without pc-gym installed (it says which), prints the three tables and
    writes them to its results file as printed."""
    out = _bench("compare_pcgym.py", "--batches", "1", "8", "--steps", "5",
                 "--pcgym-steps", "20", "--repeats", "1",
                 "--results", str(tmp_path / "r.json"))  # fmt: skip
    assert out.returncode == 0, out.stderr[-3000:]
    assert "| torchrl-pc `step_and_maybe_reset`, 8 plants | " in out.stdout
    assert "| torchrl-pc gymnasium adapter (1 plant) | " in out.stdout
    assert "| torchrl-pc `cstr` (RK4, 3 substeps), 8 plants | " in out.stdout
    assert "| 8 | " in out.stdout  # the bare-loop comparison
    assert "pc-gym `first_order_system` (CasADi)" in out.stdout or "not installed" in out.stdout
    results = json.loads((tmp_path / "r.json").read_text())
    tables = results["tables"]
    assert set(tables) == {"nonlinear", "linear", "bare"}
    for table in tables.values():
        for row in table["rows"]:
            assert "| " + " | ".join(row) + " |" in out.stdout
    assert [r[0] for r in tables["bare"]["rows"]] == ["1", "8"]
    assert "benchmarks/env_throughput.py" in results["measures"]  # its bare loop


@pytest.mark.slow
def test_relearn_benchmark_runs(tmp_path, _bench):
    fig = tmp_path / "relearn.png"  # the figure runs the re-learned run's deployed controller
    out = _bench("relearn.py", "--seeds", "0", "--probe-frames", "32", "--figure", str(fig),
                 "--results", str(tmp_path / "r.json"))  # fmt: skip
    assert out.returncode == 0, out.stderr[-3000:]
    assert "| model-based, 32-s probes | " in out.stdout
    assert fig.stat().st_size > 10_000
    table = json.loads((tmp_path / "r.json").read_text())["tables"]["relearn"]  # the page's
    assert table["rows"][0][0] == "model-based, 32-s probes" and table["rows"][0][1] == "1/1"
    assert "| " + " | ".join(table["rows"][0]) + " |" in out.stdout


@pytest.mark.slow
def test_scaling_benchmark_runs(tmp_path, _bench):
    out = _bench("scaling.py", "--plants", "1", "16", "--states", "1", "3", "--train-plants",
                 "16", "--train-states", "2", "--max-wall", "3", "--steps", "3", "--repeats",
                 "1", "--figure", str(tmp_path / "s.png"),
                 "--results", str(tmp_path / "r.json"))  # fmt: skip
    assert out.returncode == 0, out.stderr[-3000:]
    for row in ("| 16 | ", "| 3 | ", "| 2 | "):
        assert row in out.stdout
    assert (tmp_path / "s.png").is_file()
    results = json.loads((tmp_path / "r.json").read_text())
    tables = results["tables"]
    assert [r[0] for r in tables["plants"]["rows"]] == ["1", "16"]
    assert [r[:2] for r in tables["states"]["rows"]] == [[1, 2], [3, 10]]  # auto: 2(k-1), +2
    assert [r[0] for r in tables["training"]["rows"]] == ["16"]
    assert [r[0] for r in tables["train_states"]["rows"]] == [2]
    assert "benchmarks/env_throughput.py" in results["measures"]  # its timing loop


@pytest.mark.slow
def test_compare_sb3_benchmark_runs(tmp_path, _bench):
    out = _bench("compare_sb3.py", "--seeds", "0", "--budget", "3", "--jobs", "1",
                 "--algos", "TD3", "--presets", "sample_efficient", "--stability", "0",
                 "--results", str(tmp_path / "r.json"))  # fmt: skip
    assert out.returncode == 0, out.stderr[-3000:]
    assert "| torchrl-pc sample_efficient | " in out.stdout
    assert "| SB3 TD3 (noise 0.1) | " in out.stdout or "not installed" in out.stdout
    tables = json.loads((tmp_path / "r.json").read_text())["tables"]  # what the page shows
    runs, summary = tables["runs"]["rows"], tables["summary"]["rows"]
    assert [r[:2] for r in runs][0] == ["torchrl-pc sample_efficient", 0]
    assert [r[0] for r in summary] == [r[0] for r in runs]  # one seed: one row per run
    for row in summary:
        assert "| " + " | ".join(row) + " |" in out.stdout


@pytest.mark.slow
def test_profile_training_benchmark_runs(tmp_path, _bench):
    out = _bench("profile_training.py", "--frames", "1280", "--top", "5",
                 "--set", "export.onnx=false",  # the finish phase is there without it
                 "--results", str(tmp_path / "r.json"))  # fmt: skip
    assert out.returncode == 0, out.stderr[-3000:]
    for phase in ("| collect | ", "| update | ", "| evaluate | ", "| finish (export"):
        assert phase in out.stdout
    assert "tottime" in out.stdout
    tables = json.loads((tmp_path / "r.json").read_text())["tables"]
    phases = {r[0]: float(r[1]) for r in tables["phases"]["rows"]}
    total = phases.pop("total")
    assert {"collect", "update", "evaluate"} <= set(phases)
    assert abs(sum(phases.values()) - total) < 0.05  # the shares add up
    assert len(tables["profile"]["rows"]) == 5


@pytest.mark.slow
def test_time_to_solve_runs_both_loss_implementations_to_the_same_frames(tmp_path, _bench):
    out = _bench("time_to_solve.py", "--seeds", "0", "--presets", "fast", "--stability", "0",
                 "--implementations", "direct", "torchrl",
                 "--set", "collector.total_frames=3072", "eval.every_frames=1024",
                 "export.onnx=false", "--results", str(tmp_path / "r.json"))  # fmt: skip
    assert out.returncode == 0, out.stderr[-3000:]
    printed = [line.split() for line in out.stdout.splitlines() if line.startswith("fast/")]
    runs = [r for r in printed if r[1] == "0"]  # one row per run (then one per preset)
    assert [r[0] for r in runs] == ["fast/direct", "fast/torchrl"], out.stdout
    # same numbers: same frames and updates (only the wall time may differ)
    assert runs[0][4:6] == runs[1][4:6] and int(runs[0][5]) > 0
    tables = json.loads((tmp_path / "r.json").read_text())["tables"]  # what the page shows
    assert [[str(v) for v in r] for r in tables["runs"]["rows"]] == runs


def test_env_throughput_benchmark_runs_and_writes_its_results(tmp_path, _bench):
    out = _bench("env_throughput.py", "--steps", "5", "--batches", "1", "8", "--repeats", "1",
                 "--results", str(tmp_path / "r.json"))  # fmt: skip
    assert out.returncode == 0, out.stderr[-3000:]
    rows = json.loads((tmp_path / "r.json").read_text())["tables"]["throughput"]["rows"]
    assert [r[0] for r in rows] == [1, 8] and all(r[3].endswith("x") for r in rows)
    assert any(line.split()[0] == "8" and rows[1][2] in line for line in out.stdout.splitlines())


def test_family_step_benchmark_runs(_bench):
    out = _bench("family_step.py", "--batches", "8", "--steps", "5", "--repeats", "1")
    assert out.returncode == 0, out.stderr[-3000:]
    assert "x" in out.stdout.splitlines()[-1] and "family us/step" in out.stdout


def test_a_study_reuses_only_a_run_its_own_commit_trained(tmp_path, monkeypatch):
    """``benchmarks/model_error.py`` picks up the runs a killed study finished, never a run
    of another commit: that run measured other code, and its numbers would go out under
    this commit's name."""
    monkeypatch.syspath_prepend(str(ROOT / "benchmarks"))
    from provenance import TRAINED_ON, commit, mark_trained, reusable

    run = tmp_path / "run"
    run.mkdir()
    assert not reusable(run)  # not finished
    (run / "summary.json").write_text("{}")
    assert not reusable(run)  # finished, by code no commit names
    mark_trained(run)
    assert (run / TRAINED_ON).read_text() == commit() + "\n" and reusable(run)
    (run / TRAINED_ON).write_text("0000000\n")
    assert not reusable(run)  # another commit's
    assert not reusable(tmp_path / "missing")


@pytest.mark.slow
def test_a_killed_study_stops_the_runs_it_is_training(tmp_path):
    """SIGTERM to ``benchmarks/model_error.py`` (a kill, a cancelled job) stops the training
    processes it started too: they save their checkpoints and exit with it, where before
    they trained on, orphaned, beside the next study's runs."""
    import os
    import signal
    import time

    run = tmp_path / "paper_machine_nominal_s0"
    study = subprocess.Popen(
        [sys.executable, str(ROOT / "benchmarks" / "model_error.py"), "--plant",
         "paper_machine", "--seeds", "0", "--kinds", "nominal", "--frames", "10000000",
         "--jobs", "1", "--out", str(tmp_path)],
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip

    def training() -> list[int]:  # the processes whose command line names the run
        pids = []
        for proc in Path("/proc").iterdir():
            try:
                if proc.name.isdigit() and str(run) in (proc / "cmdline").read_text():
                    pids.append(int(proc.name))
            except OSError:
                continue
        return pids

    def rows() -> int:  # of the run's history.csv: the header, then one per batch
        try:
            return len((run / "history.csv").read_text().splitlines())
        except OSError:
            return 0

    deadline = time.time() + 120
    while rows() < 2:  # the first batch is in: the run is training
        assert study.poll() is None and time.time() < deadline, study.communicate()[1][-3000:]
        time.sleep(0.1)
    (child,) = training()
    study.send_signal(signal.SIGTERM)
    assert study.wait(timeout=60) == 128 + signal.SIGTERM
    assert training() == [], "a training process outlived the study"
    assert (run / "checkpoint.pt").is_file()  # the run saved on its way out
    with pytest.raises(ProcessLookupError):
        os.kill(child, 0)


def test_ci_time_reads_the_pytest_summary_of_a_ci_log():
    sys.path.insert(0, str(ROOT / "benchmarks"))
    from ci_time import parse_summary  # benchmarks/ci_time.py

    log = "...\n= 25 slowest durations =\n725 passed, 3 skipped, 22 warnings in 808.26s (0:13:28)\n"
    assert parse_summary(log) == {"passed": 725, "failed": 0, "skipped": 3, "seconds": 808.26}
    one = "12 passed in 3.5s"
    assert parse_summary(one) == {"passed": 12, "failed": 0, "skipped": 0, "seconds": 3.5}
    failed = "1 failed, 756 passed, 3 skipped, 24 warnings in 908.06s (0:15:08)"  # stop 38
    assert parse_summary(failed) == {"passed": 756, "failed": 1, "skipped": 3, "seconds": 908.06}
    assert parse_summary("make: *** [Makefile:40: test] Error 2") is None


def test_ci_time_reads_the_slowest_tests_of_a_ci_log():
    sys.path.insert(0, str(ROOT / "benchmarks"))
    from ci_time import by_file, parse_durations  # benchmarks/ci_time.py

    log = (
        "= slowest 3 durations =\n"
        "61.23s call     tests/test_deploy.py::test_a[fopdt]\n"
        "12.00s setup    tests/test_deploy.py::test_b\n"
        "0.50s teardown tests/test_x.py::test_c\n"
        "(2 durations < 0.005s hidden.)\n"
        "725 passed, 3 skipped in 808.26s (0:13:28)\n"
    )
    assert parse_durations(log) == [
        (61.23, "call", "tests/test_deploy.py::test_a[fopdt]"),
        (12.0, "setup", "tests/test_deploy.py::test_b"),
        (0.5, "teardown", "tests/test_x.py::test_c"),
    ]
    assert parse_durations("12 passed in 3.5s") == []
    # summed per test file, the most seconds first
    files = by_file(parse_durations(log))
    assert [(f, round(s, 2), k) for f, s, k in files] == [
        ("tests/test_deploy.py", 73.23, 2),
        ("tests/test_x.py", 0.5, 1),
    ]
    assert by_file([]) == []


@pytest.mark.slow
def test_tracking_quality_benchmark_runs(tmp_path, _bench):
    out = _bench("tracking_quality.py", "--preset", "fast", "--seeds", "0", "--scenarios",
                 "nominal", "unseen_setpoints", "--set", "collector.total_frames=1024",
                 "export.onnx=false", "--results", str(tmp_path / "r.json"))  # fmt: skip
    assert out.returncode == 0, out.stderr[-3000:]
    tables = json.loads((tmp_path / "r.json").read_text())["tables"]
    seeds, targets = tables["seeds"], tables["targets"]
    assert seeds["columns"][4:] == ["nominal", "unseen_setpoints"]
    assert [r[0] for r in seeds["rows"]][-2:] == ["ddpg", "median"]  # after the baselines
    assert "deadbeat" in [r[0] for r in seeds["rows"]]
    goals = [r[0] for r in targets["rows"]]
    assert goals[0] == "solved" and "`unseen_setpoints` all settled" in goals
    assert not any("output_noise" in g for g in goals)  # a target it did not measure
    for row in targets["rows"]:
        assert "| " + " | ".join(row) + " |" in out.stdout
        assert row[2] in ("met", "**not met**", "met on the median, not on every seed")


@pytest.mark.slow
def test_model_error_benchmark_runs(tmp_path, _bench):
    out = _bench(
        "model_error.py", "--plant", "paper_machine", "--seeds", "0", "--frames", "1024",
        "--variants", "nominal", "delay +2", "--out", str(tmp_path),
        "--results", str(tmp_path / "results.json"),
    )  # fmt: skip
    assert out.returncode == 0, out.stderr[-3000:]
    assert "| delay +2 | " in out.stdout and "family-trained: worst IAE" in out.stdout
    assert (tmp_path / "paper_machine_robust_s0" / "controller.onnx").is_file()
    assert (tmp_path / "paper_machine_robust_s0" / "trained_on.txt").is_file()  # reusable
    results = json.loads((tmp_path / "results.json").read_text())  # what a page renders
    grid = results["tables"]["grid"]
    assert [r[0] for r in grid["rows"]] == ["nominal", "delay +2"]
    assert grid["columns"][:3] == ["variant", "nominal-trained", "family-trained"]
    assert "model_error.py --plant paper_machine" in results["provenance"]["command"]
    assert results["measures"] == ["torchrl_pc", "benchmarks/model_error.py"]
    (row,) = results["tables"]["family"]["rows"]  # the page's cross-plant summary row
    assert row[0] == "`paper_machine` (1 seed)" and "| " + " | ".join(row) + " |" in out.stdout
    assert "memory" not in results["tables"]  # the GRU kind did not run


@pytest.mark.skipif(
    importlib.util.find_spec("pcgym") is None,
    reason="pc-gym is not installed (pip install -e '.[pcgym]'): the task's cost is not checked",
)
def test_the_pcgym_task_cost_is_pcgym_s_reward_and_both_envs_give_it():
    """``benchmarks/compare_pcgym_task.py`` scores every controller by one cost: pc-gym's
    rewards summed over its own env's episode are minus that cost of the episode's states
    and inputs, and this project's env replaying the same inputs from the task's state
    gives the same cost (the plants agree to 1e-4)."""
    import torch

    sys.path.insert(0, str(ROOT / "benchmarks"))
    import compare_pcgym_task as task
    from pcgym import make_env

    from torchrl_pc.plants import cstr

    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, size=task.STEPS)
    env = make_env(task.pcgym_params(noise=False))
    env.reset()
    rewards, ca = [], []
    for a in actions:
        _, r, _, _, _ = env.step(np.array([a]))
        rewards.append(r), ca.append(float(env.state[0]))
    lo, hi = task.TC_BOX
    tc = lo + (actions + 1) * (hi - lo) / 2
    assert abs(-sum(rewards) - task.task_cost(ca, tc)) < 1e-9 * task.task_cost(ca, tc)
    replay = iter(torch.tensor(tc).reshape(-1, 1, 1).float())
    ours, _ = task.run_task(lambda obs: next(replay), task.task_env(cstr()))
    assert abs(ours / task.task_cost(ca, tc) - 1) < 1e-3


def test_baselines_table_bolds_the_best_baseline_and_judges_the_deployed_controller():
    sys.path.insert(0, str(ROOT / "benchmarks"))
    import baselines  # benchmarks/baselines.py

    def s(iae):
        return {"mean_iae": iae}

    metrics = {
        "nominal": {"ddpg": s(4.0), "ddpg + trim": s(2.0), "PI (SIMC)": s(3.0), "MPC": s(2.5)},
        "input_load": {"ddpg": s(9.0), "ddpg + trim": s(6.0), "PI (SIMC)": s(1.5), "MPC": s(2)},
        "model_error": {"grid": []},  # a report's model-error section is not a scenario
    }
    columns, rows = baselines.table(metrics)
    assert columns == ["scenario", "ddpg", "ddpg + trim", "PI (SIMC)", "MPC",
                       "ddpg + trim / best baseline"]  # fmt: skip
    assert rows == [
        ["nominal", "4", "2", "3", "**2.5**", "**0.80x**"],
        ["input_load", "9", "6", "**1.5**", "2", "4.00x"],
    ]
    bare = {k: {c: v for c, v in per.items() if c != "ddpg + trim"}
            for k, per in metrics.items() if k != "model_error"}  # fmt: skip
    columns, rows = baselines.table(bare)
    assert columns[-1] == "ddpg / best baseline" and rows[0][-1] == "1.60x"


def test_nonlinear_tables_render_from_a_recorded_run_without_running_it(tmp_path):
    sys.path.insert(0, str(ROOT / "benchmarks"))
    import nonlinear  # benchmarks/nonlinear.py

    def run(seed, solved, iae):
        return {"seed": seed, "solved": solved, "frames": 1024 * (seed + 1),
                "wall_time_s": 10.0, "mean_iae": iae, "settled_fraction": 1.0}  # fmt: skip

    recorded = {  # the JSON the script wrote before results files: provenance at the top
        "command": "python benchmarks/nonlinear.py --out x.json", "commit": "abc1234",
        "date": "2026-12-18", "cores": 2, "machine": "x86_64", "torch": "2.14.1",
        "plant": "cstr", "criterion": "wide_range_scaled",
        "baselines": {"PI (SIMC), linearised": {"mean_iae": 3.0, "settled_fraction": 1.0},
                      "MPC + KF (N=10), linearised": {"mean_iae": 2.0, "settled_fraction": 1.0},
                      "NMPC, true model (N=10, oracle)": {"mean_iae": 1.0,
                                                          "settled_fraction": 1.0}},
        "learned": [run(0, True, 1.1), run(1, False, 1.6), run(2, True, 1.3)],
    }  # fmt: skip
    (tmp_path / "old.json").write_text(json.dumps(recorded))
    nonlinear.render_recorded(tmp_path / "old.json", tmp_path / "r.json")
    results = json.loads((tmp_path / "r.json").read_text())
    assert results["provenance"]["commit"] == "abc1234"  # the recorded run's, not this one's
    assert results["provenance"]["torchrl"] is None and results["provenance"]["dirty"] is None
    rows = results["tables"]["controllers"]["rows"]
    assert rows[0][1:] == ["1.3", "1.00, 1.00, 1.00", "1.30x"]  # the median seed over the oracle
    assert [r[-1] for r in rows[1:]] == ["3.00x", "2.00x", "1.00x"]
    assert results["tables"]["targets"]["rows"] == [
        ["learned median IAE <= 0.8x the linearised MPC's", "0.65x", "met"],
        ["learned median IAE within 1.2x the NMPC oracle's", "1.30x", "not met"],
    ]


def test_pcgym_task_tables_render_from_a_recorded_run_and_judge_the_targets(tmp_path):
    sys.path.insert(0, str(ROOT / "benchmarks"))
    import compare_pcgym_task as task  # benchmarks/compare_pcgym_task.py

    def run(seed, final, reached, loose):
        return {"seed": seed, "final_cost": final, "best_cost": final, "reached": reached,
                "reached_loose": loose, "total_steps": 1000, "total_wall_s": 50.0}  # fmt: skip

    recorded = {  # the JSON the script wrote before results files
        "command": "python benchmarks/compare_pcgym_task.py --out x.json", "commit": "abc1234",
        "date": "2026-12-18", "cores": 2, "machine": "x86_64", "torch": "2.14.1",
        "oracle": {"nmpc": {"cost": 100.0, "eval_s": 1.0}},
        "runs": {"torchrl-pc (recipe defaults)": [run(0, 105.0, [2.0, 512], [1.0, 256]),
                                                  run(1, 107.0, [4.0, 1024], [3.0, 768])],
                 "SB3 SAC on pc-gym": [run(1, 120.0, [300.0, 9000], [100.0, 4000])]},
    }  # fmt: skip
    (tmp_path / "old.json").write_text(json.dumps(recorded))
    task.render_recorded(tmp_path / "old.json", tmp_path / "r.json")
    results = json.loads((tmp_path / "r.json").read_text())
    assert results["provenance"]["commit"] == "abc1234"
    runs = results["tables"]["runs"]["rows"]
    assert runs[0][:7] == ["torchrl-pc (recipe defaults), seeds 0, 1", "2/2", "3.0, 768",
                           "2/2", "2.0, 512", "106", "+6.0%"]  # fmt: skip
    assert runs[-1][0] == "oracle: NMPC, true model, N = 17" and runs[-1][5] == "100"
    assert [r[1:] for r in results["tables"]["targets"]["rows"]] == [
        ["100.0x", "met"],  # 300 s against the median 3 s
        ["50.0x", "-"],
        ["+6.0% against +20.0%", "met"],
    ]
