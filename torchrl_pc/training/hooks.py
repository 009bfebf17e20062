"""Hooks: the parts of a training run that watch it at named stages and own their state.

:func:`~torchrl_pc.training.loop.train` calls every hook of the run at each stage, in the
order of one batch (TorchRL's ``Trainer`` hook stages and SB3's callbacks are the anchors):

=====================  ==================================================================
stage                  when
=====================  ==================================================================
``on_start(run)``      once, the run built (and resumed): before the first batch
``on_collect``         ``(run, batch)``: a batch collected and stored
``on_update``          ``(run, losses)``: the batch's updates made (losses None for 0)
``on_evaluate``        ``(run, result)``: an evaluation made, the evaluated weights still in
                       the actor (``eval.policy=target``: the target's)
``should_stop(run)``   a stop reason (str) to end the run, or None
``on_batch_end(run)``  the batch done and the run going on
``on_checkpoint``      ``(run, path)``: ``checkpoint.pt`` written
``on_finish``          ``(run, summary)``: ``summary.json`` written
=====================  ==================================================================

A hook's :meth:`Hook.state_dict` goes into the checkpoint under ``hooks[<name>]`` and back
through :meth:`Hook.load_state_dict` on resume, so a new hook (a custom early stop, a
reporter) is added with ``train(..., hooks=[...])`` without touching the run:

>>> class StopAtIAE(Hook):
...     name = "stop_at_iae"
...     def __init__(self, iae):
...         self.iae, self.seen = iae, []
...     def on_evaluate(self, run, result):
...         self.seen.append(result["summary"]["mean_iae"])
...     def should_stop(self, run):
...         return "iae_reached" if self.seen and self.seen[-1] < self.iae else None
...     def state_dict(self):
...         return {"seen": list(self.seen)}
...     def load_state_dict(self, state):
...         self.seen = list(state["seen"])

The run's own hooks, first in every stage: :class:`SolveMonitor` (the solved criterion's
history and the kept policy), :class:`WallClockLimit`, :class:`MetricsLogger`
(``history.csv`` and the experiment logger) and :class:`Checkpointer` (when to checkpoint).
"""

from __future__ import annotations

import copy
import time
from collections.abc import Callable, Sequence

from torchrl_pc.evaluation.plots import plot_responses
from torchrl_pc.training.history import History
from torchrl_pc.training.logging import finish_logger, log_figure, make_logger
from torchrl_pc.training.solve import SolveTracker
from torchrl_pc.validation import ValidationError

__all__ = [
    "Hook",
    "Hooks",
    "SolveMonitor",
    "WallClockLimit",
    "MetricsLogger",
    "Checkpointer",
    "EvalCallback",
    "STAGES",
]

#: The stages, in the order of one batch (then the checkpoint's and the finish's).
STAGES = (
    "on_start",
    "on_collect",
    "on_update",
    "on_evaluate",
    "should_stop",
    "on_batch_end",
    "on_checkpoint",
    "on_finish",
)


class Hook:
    """A part of a run called at the stages of the module docstring; override what you
    need. ``name`` keys its state in the checkpoint (unique in a run)."""

    name: str = "hook"

    def on_start(self, run) -> None: ...

    def on_collect(self, run, batch) -> None: ...

    def on_update(self, run, losses) -> None: ...

    def on_evaluate(self, run, result: dict) -> None: ...

    def should_stop(self, run) -> str | None:
        return None

    def on_batch_end(self, run) -> None: ...

    def on_checkpoint(self, run, path) -> None: ...

    def on_finish(self, run, summary: dict) -> None: ...

    def state_dict(self) -> dict:
        """What the checkpoint keeps of this hook (plain containers and tensors)."""
        return {}

    def load_state_dict(self, state: dict) -> None: ...


class Hooks:
    """The hooks of a run, called in order; names checked unique at construction."""

    def __init__(self, hooks: Sequence[Hook]):
        self.hooks = list(hooks)
        names = [h.name for h in self.hooks]
        twice = sorted({n for n in names if names.count(n) > 1})
        if twice:
            raise ValidationError(
                f"hooks: the names {twice} are given to more than one hook; a hook's name "
                "keys its state in the checkpoint, give each its own"
            )
        self.by_name = dict(zip(names, self.hooks, strict=True))

    def call(self, stage: str, run, *args) -> None:
        for h in self.hooks:
            getattr(h, stage)(run, *args)

    def stop_reason(self, run) -> str | None:
        """The first hook's stop reason, or None."""
        for h in self.hooks:
            if (reason := h.should_stop(run)) is not None:
                return reason
        return None

    def state_dict(self) -> dict:
        return {h.name: h.state_dict() for h in self.hooks}

    def load_state_dict(self, state: dict) -> None:
        """Each hook's state where the checkpoint has one (a hook new to a resumed run
        starts afresh)."""
        for name, s in state.items():
            if name in self.by_name:
                self.by_name[name].load_state_dict(s)


class SolveMonitor(Hook):
    """The solved criterion's history (:class:`~torchrl_pc.training.solve.SolveTracker`)
    and the kept policy: at each evaluation it may keep the evaluated actor's weights
    (exported at the end); at the first solve it scales both learning rates by
    ``optim.lr_after_solve`` and caps exploration at ``eval.sigma_after_solve``; it stops
    the run (``"solved"``) after the evaluations ``eval.evals_after_solve`` asks for."""

    name = "solve"

    def __init__(self, cfg):
        self.cfg = cfg
        self.tracker = SolveTracker(keep=cfg.eval.keep)
        self.kept_actor: dict | None = None  # the actor's weights finish() exports
        self._evaluated = False

    def on_collect(self, run, batch) -> None:
        self._evaluated = False

    def on_evaluate(self, run, result: dict) -> None:
        m = result["summary"]
        verdict = self.tracker.observe(
            solved=result["solved"],
            settled_fraction=m["settled_fraction"],
            iae=m["mean_iae"],
            frames=run.frames,
            updates=run.updates,
            wall_s=run.wall_s,
        )
        if verdict.keep:
            self.keep(run)
        if verdict.first_solve:  # protect what meets the spec
            run.learner.scale_lr(self.cfg.optim.lr_after_solve)
            run.collection.noise_schedule.limit(self.cfg.eval.sigma_after_solve)
        self._evaluated = True

    @property
    def solved(self) -> bool:
        """The criterion has held at an evaluation."""
        return self.tracker.solved

    def keep(self, run) -> None:
        """Keep the actor's weights as they are now (checked finite) as the policy."""
        run.check_networks()
        self.kept_actor = copy.deepcopy(run.agent.actor_net.state_dict())

    @property
    def done_solving(self) -> bool:
        """Solved, and the evaluations asked for after the first solve are done."""
        e = self.cfg.eval
        t = self.tracker
        return e.stop_when_solved and t.solved and t.evals_after_solve >= e.evals_after_solve

    def should_stop(self, run) -> str | None:
        return "solved" if self._evaluated and self.done_solving else None

    def state_dict(self) -> dict:
        return {"tracker": self.tracker.state_dict(), "kept_actor": self.kept_actor}

    def load_state_dict(self, state: dict) -> None:
        self.tracker.load_state_dict(state["tracker"])
        self.kept_actor = state["kept_actor"]


class WallClockLimit(Hook):
    """Stops the run (``"max_wall_time_s"``) once its wall time passes ``limit_s`` (None:
    never)."""

    name = "wall_clock"

    def __init__(self, limit_s: float | None):
        self.limit_s = limit_s

    def should_stop(self, run) -> str | None:
        out = self.limit_s is not None and run.wall_s > self.limit_s
        return "max_wall_time_s" if out else None


class MetricsLogger(Hook):
    """``history.csv`` (a row per batch) and the experiment logger
    (:func:`~torchrl_pc.training.logging.make_logger`): training scalars every batch,
    the evaluation's and its response figure (every ``eval.figure_every`` evaluations and
    when solved), the summary at the end. Its state is the rows the history holds at the
    checkpoint: a resume cuts the file back to them."""

    name = "metrics"

    def __init__(self, cfg):
        self.cfg = cfg
        self.resume_rows: int | None = None
        self.history: History | None = None
        self.logger = None

    def on_start(self, run) -> None:
        self.history = History(run.run_dir / "history.csv", resume_rows=self.resume_rows)
        self.logger = make_logger(self.cfg.logger, run.run_dir, self.cfg.to_dict())

    def on_collect(self, run, batch) -> None:
        self.history.open_row(
            frames=run.frames,
            updates=run.updates,
            wall_s=round(run.wall_s, 4),
            train_reward=float(batch["next", "reward"].mean()),
            sigma=run.collection.sigma,
        )

    def on_update(self, run, losses) -> None:
        if losses is not None:
            self.history.update(
                updates=run.updates,
                loss_value=losses["loss_value"].item(),
                loss_actor=losses["loss_actor"].item(),
            )
        if self.logger is None or self.history.last is None:
            return
        row = self.history.last
        for k in ("train_reward", "loss_value", "loss_actor", "sigma", "updates"):
            if k in row:
                self.logger.log_scalar(f"train/{k}", row[k], run.frames)

    def on_evaluate(self, run, result: dict) -> None:
        m = result["summary"]
        self.history.update(**{f"eval_{k}": float(v) for k, v in m.items()})
        if self.logger is None:
            return
        for k, v in m.items():
            self.logger.log_scalar(f"eval/{k}", float(v), run.frames)
        every = self.cfg.eval.figure_every
        if result["solved"] or run.evals % every == 1 or every == 1:
            fig = plot_responses(
                {"ddpg": result["traj"]}, plant=run.plant, title=f"frames {run.frames}"
            )
            log_figure(self.logger, "eval/response", fig, run.frames, run.run_dir)

    def on_checkpoint(self, run, path) -> None:
        self.history.flush()

    def on_finish(self, run, summary: dict) -> None:
        if self.logger is not None:
            for k in ("solved", "wall_time_s", "frames", "updates"):
                self.logger.log_scalar(f"summary/{k}", float(summary[k]), run.frames)
            finish_logger(self.logger)

    def state_dict(self) -> dict:
        return {"history_rows": self.history.rows_written}

    def load_state_dict(self, state: dict) -> None:
        self.resume_rows = int(state["history_rows"])


class Checkpointer(Hook):
    """Checkpoints the run every ``checkpoint.every_evals`` evaluations or
    ``checkpoint.every_s`` seconds (0 turns either off), counted from the last
    checkpoint (or the start)."""

    name = "checkpointer"

    def __init__(self, cfg):
        self.every_evals, self.every_s = cfg.checkpoint.every_evals, cfg.checkpoint.every_s
        self._at = (0, time.perf_counter())

    def on_start(self, run) -> None:
        self._at = (run.evals, time.perf_counter())

    def due(self, run) -> bool:
        evals, t = self._at
        return (self.every_evals > 0 and run.evals - evals >= self.every_evals) or (
            self.every_s > 0 and time.perf_counter() - t >= self.every_s
        )

    def on_batch_end(self, run) -> None:
        if self.due(run):
            run.checkpoint()

    def on_checkpoint(self, run, path) -> None:
        self._at = (run.evals, time.perf_counter())


class EvalCallback(Hook):
    """``fn(result, run)`` after every evaluation (``train(on_eval=...)``: a sweep reports
    to Ray Tune here)."""

    name = "on_eval"

    def __init__(self, fn: Callable):
        self.fn = fn

    def on_evaluate(self, run, result: dict) -> None:
        self.fn(result, run)
