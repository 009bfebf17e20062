"""A run made of parts: its checkpoint is the union of its parts' state, a hook added from
outside stops it and resumes with its own state, and a checkpoint of the previous layout
resumes to the same numbers."""

import json
import os
import signal

import pytest
import torch

from torchrl_pc.training import (
    TrainingInterrupted,
    TrainingRun,
    load_checkpoint,
    make_config,
    train,
)
from torchrl_pc.training.checkpoint import upgrade_checkpoint
from torchrl_pc.training.collection import Collection
from torchrl_pc.training.hooks import STAGES, Hook, Hooks
from torchrl_pc.training.judge import Judge
from torchrl_pc.training.learner import Learner
from torchrl_pc.validation import ValidationError

from test_reliability import _cfg as reliability_cfg


def _cfg(**sections):
    """test_reliability's small run, checkpointed at every evaluation."""
    return reliability_cfg(**{"checkpoint": {"every_evals": 1}, **sections})


class StopAfterEvals(Hook):
    """A custom early stop: ends the run after ``n`` evaluations, counting across a resume;
    records every stage it sees."""

    name = "stop_after_evals"

    def __init__(self, n):
        self.n, self.evals, self.stages = n, 0, []

    def __getattribute__(self, attr):
        if attr in STAGES:
            object.__getattribute__(self, "stages").append(attr)
        return object.__getattribute__(self, attr)

    def on_evaluate(self, run, result):
        self.evals += 1

    def should_stop(self, run):
        return "enough_evaluations" if self.evals >= self.n else None

    def state_dict(self):
        return {"evals": self.evals}

    def load_state_dict(self, state):
        self.evals = state["evals"]


def test_the_checkpoint_is_the_union_of_the_parts_state(tmp_path):
    run = TrainingRun(make_config(_cfg()), tmp_path)
    try:
        run.collect()
        state = run.state_dict()
    finally:
        run.close()
    parts = [*Learner.STATE_KEYS, *Collection.STATE_KEYS, *Judge.STATE_KEYS]
    assert len(parts) == len(set(parts))  # each entry has one owner
    assert set(state) == set(parts) | {"hooks", "rng", "counters", "config"}
    assert set(state["hooks"]) == {"solve", "wall_clock", "metrics", "checkpointer"}


@pytest.mark.slow
def test_a_hook_from_outside_stops_the_run_and_resumes_with_its_state(tmp_path):
    hook = StopAfterEvals(2)
    s = train(_cfg(), tmp_path, progress=False, hooks=[hook])
    assert s["stop_reason"] == "enough_evaluations" and s["total_frames"] == 2048
    ck = load_checkpoint(tmp_path)
    assert ck["hooks"]["stop_after_evals"] == {"evals": 2}
    # one batch: collect, update, evaluate, stop; the start, the checkpoint and the finish
    seen = hook.stages
    assert seen[0] == "on_start" and seen[-1] == "on_finish"
    assert seen[1:6] == ["on_collect", "on_update", "should_stop", "on_batch_end", "on_collect"]
    assert "on_evaluate" in seen and "on_checkpoint" in seen

    again = StopAfterEvals(3)  # resumed: it counts on from the checkpoint's 2
    r = train(
        _cfg(resume=str(tmp_path), collector={"total_frames": 8192}),
        tmp_path,
        progress=False,
        hooks=[again],
    )
    assert (r["stop_reason"], r["total_frames"], again.evals) == ("enough_evaluations", 3072, 3)


class SignalAtEval(Hook):
    """Sends ``sig`` to this very process at the first evaluation, as a kill from outside."""

    name = "signal_at_eval"

    def __init__(self, sig):
        self.sig = sig

    def on_evaluate(self, run, result):
        os.kill(os.getpid(), self.sig)


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_a_signal_saves_the_run_and_stops_its_caller_too(tmp_path, sig):
    """A caller that trains run after run (a benchmark's seeds) must stop at a signal, not
    record the interrupted run as done and go on to the next: ``train`` saves, then raises
    TrainingInterrupted (a KeyboardInterrupt, which ``except Exception`` does not catch)."""
    done = []
    with pytest.raises(TrainingInterrupted) as stop:
        for seed in (0, 1):
            try:
                s = train(_cfg(seed=seed), tmp_path / str(seed), progress=False,
                          hooks=[SignalAtEval(sig)])  # fmt: skip
            except Exception:  # a caller's error handling: the signal goes through it
                continue
            done.append(s)
    assert done == [] and not (tmp_path / "1").exists()
    assert stop.value.signal == signal.Signals(sig).name and stop.value.run_dir == tmp_path / "0"
    assert isinstance(stop.value, KeyboardInterrupt)
    on_disk = json.loads((tmp_path / "0" / "summary.json").read_text())
    assert on_disk == stop.value.summary and on_disk["stop_reason"] == "interrupted"
    assert load_checkpoint(tmp_path / "0")["counters"]["frames"] == on_disk["total_frames"]
    assert on_disk["total_frames"] < _cfg()["collector"]["total_frames"]


def test_two_hooks_of_one_name_are_refused():
    with pytest.raises(ValidationError, match=r"hooks: the names \['stop_after_evals'\]"):
        Hooks([StopAfterEvals(1), StopAfterEvals(2)])


@pytest.mark.slow
def test_a_checkpoint_of_the_previous_layout_resumes_to_the_same_numbers(tmp_path):
    """Before the run had parts, the solve history, the kept actor, the history's rows and
    the exploration cap were top-level entries and a counter: such a checkpoint resumes
    to what the uninterrupted run gives."""
    full = train(_cfg(), tmp_path / "full", progress=False)
    train(_cfg(collector={"total_frames": 2048}), tmp_path / "old", progress=False)
    ck = load_checkpoint(tmp_path / "old")
    hooks = ck.pop("hooks")
    exploration = ck.pop("exploration")
    ck["solve"] = hooks["solve"]["tracker"]
    ck["best_actor"] = hooks["solve"]["kept_actor"]
    ck["history_rows"] = hooks["metrics"]["history_rows"]
    ck["counters"]["sigma_cap"] = exploration["sigma_cap"]
    torch.save(ck, tmp_path / "old" / "checkpoint.pt")  # as the previous release wrote it
    assert upgrade_checkpoint(ck)["hooks"]["solve"]["tracker"] == hooks["solve"]["tracker"]
    resumed = train(_cfg(resume=str(tmp_path / "old")), tmp_path / "old", progress=False)
    assert resumed["last_eval"] == full["last_eval"]
    assert resumed["total_updates"] == full["total_updates"]
    del ck["history_rows"]  # older still: refused by name
    torch.save(ck, tmp_path / "old" / "checkpoint.pt")
    with pytest.raises(ValueError, match="history_rows"):
        train(_cfg(resume=str(tmp_path / "old")), tmp_path / "old", progress=False)
