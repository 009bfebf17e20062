"""The one guarded helper around TorchRL's internal state: round trips, loud failures,
and no private TorchRL access anywhere else in the package."""

import io
import re
from pathlib import Path

import pytest
import torch
from tensordict import TensorDict
from torchrl.envs.utils import ExplorationType, set_exploration_type

from torchrl_pc.agents import make_agent
from torchrl_pc.envs import ProcessControlEnv
from torchrl_pc.plants import paper_machine
from torchrl_pc.training.builders import make_collector, make_replay_buffer
from torchrl_pc.training.config import ReplayConfig
from torchrl_pc.training.torchrl_state import (
    TorchRLLayoutError,
    collector_carrier,
    load_replay_state_dict,
    replay_state_dict,
    set_collector_carrier,
)

PACKAGE = Path(__file__).resolve().parents[1] / "torchrl_pc"


def _buffer(prioritized=True):
    return make_replay_buffer(ReplayConfig(size=64, batch_size=8, prioritized=prioritized), seed=3)


def _roundtrip(state):
    buf = io.BytesIO()
    torch.save(state, buf)
    buf.seek(0)
    return torch.load(buf, weights_only=True)


@pytest.mark.parametrize("prioritized", [True, False])
def test_replay_state_round_trips_through_weights_only(prioritized):
    rb = _buffer(prioritized)
    rb.extend(TensorDict({"x": torch.randn(80, 3)}, [80]))  # wraps: 80 > 64
    for _ in range(4):
        s = rb.sample()
        s["td_error"] = torch.rand(8)
        if prioritized:
            rb.update_tensordict_priority(s)
    if prioritized:
        rb.sampler.beta = 0.7
    other = _buffer(prioritized)
    load_replay_state_dict(other, _roundtrip(replay_state_dict(rb)))
    assert len(other) == len(rb) == 64
    for _ in range(3):
        a, b = rb.sample(), other.sample()
        assert torch.equal(a["x"], b["x"]) and torch.equal(a["index"], b["index"])
        if prioritized:
            assert torch.equal(a["priority_weight"], b["priority_weight"])
            a["td_error"] = b["td_error"] = torch.rand(8)
            rb.update_tensordict_priority(a), other.update_tensordict_priority(b)
    new = TensorDict({"x": torch.randn(5, 3)}, [5])
    rb.extend(new.clone()), other.extend(new.clone())  # the write cursor came along
    assert torch.equal(rb.storage[torch.arange(64)]["x"], other.storage[torch.arange(64)]["x"])
    if prioritized:
        assert other.sampler.beta == 0.7


def test_a_changed_sampler_schema_fails_loudly():
    rb = _buffer()
    rb.extend(TensorDict({"x": torch.randn(10, 3)}, [10]))
    state = replay_state_dict(rb)
    state["_sampler"]["_schema_version"] = 99
    with pytest.raises(TorchRLLayoutError, match="schema 99"):
        load_replay_state_dict(_buffer(), state)
    with pytest.raises(ValueError, match="uniform"):
        load_replay_state_dict(_buffer(prioritized=False), replay_state_dict(rb))


def test_collector_carrier_round_trip_and_loud_failure():
    env = ProcessControlEnv(paper_machine(), batch_size=[4], seed=0)
    agent = make_agent(env)
    col = make_collector(env, agent.policy, frames_per_batch=8)
    with set_exploration_type(ExplorationType.RANDOM):
        next(iter(col))
    saved = collector_carrier(col).to_dict()
    assert "observation" in saved and "is_init" in saved
    set_collector_carrier(col, _roundtrip(saved))
    assert torch.equal(collector_carrier(col)["observation"], torch.as_tensor(saved["observation"]))
    with pytest.raises(TorchRLLayoutError, match="lacks"):
        set_collector_carrier(col, {"observation": saved["observation"]})
    col.shutdown()

    class Changed:  # what a TorchRL release that renames the carrier looks like
        pass

    with pytest.raises(TorchRLLayoutError, match="_carrier"):
        collector_carrier(Changed())


def test_no_private_torchrl_state_outside_the_guarded_helper():
    pattern = re.compile(
        r"\._carrier|\._beta|_sum_tree|_min_tree|_writer\._|\._rng\b|_max_priority"
    )
    offenders = [
        f"{p.relative_to(PACKAGE)}:{i}"
        for p in PACKAGE.rglob("*.py")
        if p.name != "torchrl_state.py"
        for i, line in enumerate(p.read_text().splitlines(), 1)
        if pattern.search(line)
    ]
    assert not offenders, offenders


@pytest.mark.slow
def test_plots_choose_no_backend():
    import subprocess
    import sys

    code = (
        "import matplotlib; matplotlib.use('svg');"
        "import torchrl_pc.training, torchrl_pc.evaluation.report;"
        "assert matplotlib.get_backend() == 'svg', matplotlib.get_backend()"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr[-2000:]
