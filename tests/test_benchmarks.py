"""Smoke runs of the benchmark scripts on tiny budgets: each runs and prints its table."""

import subprocess
import sys

import pytest

from conftest import ROOT


def _bench(script, *args, timeout=600):
    return subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / script), *args],
        capture_output=True,
        text=True,
        timeout=timeout,
    )


@pytest.mark.slow
def test_catalogue_benchmark_runs(tmp_path):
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
    )
    assert out.returncode == 0, out.stderr[-3000:]
    assert "| delay_dominant | " in out.stdout and "x MPC" in out.stdout
    assert "Against the best baseline of each scenario" in out.stdout
    assert (tmp_path / "delay_dominant_s0" / "policy.onnx").is_file()


@pytest.mark.slow
def test_soak_benchmark_runs(tmp_path):
    out = _bench(
        "soak.py",
        "--minutes",
        "0.4",
        "--every",
        "6",
        "--replay-size",
        "2048",
        "--out",
        str(tmp_path),
    )
    assert out.returncode == 0, out.stderr[-3000:]
    assert "every checkpoint loadable: True" in out.stdout


def test_update_cost_benchmark_runs():
    out = _bench("update_cost.py", "--updates", "3", "--repeats", "1", "--batch", "32")
    assert out.returncode == 0, out.stderr[-3000:]
    for name in ("fast 64-64", "paper 400-300 + BN"):
        assert name in out.stdout
    assert out.stdout.count("x") >= 4  # both ratios on both rows
