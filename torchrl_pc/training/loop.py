"""The DDPG training loop, Algorithm 1 of the paper, over a batched env.

:func:`train` validates the config, builds a :class:`~torchrl_pc.training.run.TrainingRun`
(which fills the replay memory with a random policy, or resumes a checkpoint), then
repeats: collect a batch from the N plants, make ``updates_per_batch`` DDPG updates,
evaluate the solved criterion every ``eval.every_frames``, checkpoint every
``checkpoint.every_evals`` evaluations or ``checkpoint.every_s`` seconds. It writes
``checkpoint.pt``, ``history.csv``, ``policy.pt2`` and ``policy.onnx``, ``response.png`` and
``summary.json`` into the run directory; ``resume`` continues with the same numbers an
uninterrupted run gives.

Nothing is lost on a stop: SIGINT or SIGTERM ends the run after the current batch
with a checkpoint and ``summary.json`` (``stop_reason: "interrupted"``), then raises
:class:`TrainingInterrupted`, so a caller that trains several runs (a benchmark's seeds,
re-learning's rounds) stops too instead of going on to the next; a second signal stops
at once. A divergence or any other exception leaves the last periodic checkpoint and a
``summary.json`` naming the error.
"""

from __future__ import annotations

import json
import warnings
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

from omegaconf import DictConfig, OmegaConf
from torchrl.checkpoint import StopOnSignal
from tqdm.auto import tqdm

from torchrl_pc.training.config import TrainConfig, make_config
from torchrl_pc.training.hooks import EvalCallback, Hook
from torchrl_pc.training.resume import frames_done, resume_dir, resumed_config
from torchrl_pc.training.run import TrainingDiverged, TrainingRun

__all__ = ["TrainingInterrupted", "train"]


class TrainingInterrupted(KeyboardInterrupt):
    """A run stopped by SIGINT or SIGTERM, raised once its checkpoint, ``summary.json`` and
    policy are written: ``summary`` (``stop_reason: "interrupted"``), ``run_dir`` (what
    ``resume=`` continues) and ``signal`` (its name, e.g. ``"SIGTERM"``).

    A :class:`KeyboardInterrupt`, as Ctrl-C is anywhere else in Python: an ``except
    Exception`` around a run does not swallow it.
    """

    def __init__(self, summary: dict, run_dir: Path):
        self.summary, self.run_dir, self.signal = summary, Path(run_dir), summary["signal"]
        super().__init__(
            f"interrupted by {self.signal} at {summary['total_frames']} frames; checkpoint "
            f"saved in {self.run_dir} (resume={self.run_dir} continues it)"
        )


def train(
    cfg: TrainConfig | Mapping,
    run_dir: str | Path,
    *,
    progress: bool = True,
    on_eval: Callable[[dict, TrainingRun], None] | None = None,
    hooks: Sequence[Hook] = (),
) -> dict:
    """Train DDPG as configured; returns the summary also written to ``summary.json``.

    Parameters
    ----------
    cfg : TrainConfig, DictConfig or mapping
        The sections of :mod:`torchrl_pc.training.config` (any subset of keys; the
        rest take the schema's defaults). Validated before anything is built.
    run_dir : path
        Where the run writes its files.
    progress : bool
        Show a tqdm progress bar.
    on_eval : callable, optional
        Called as ``on_eval(result, run)`` after every evaluation (``result`` is the
        criterion's verdict, ``result["summary"]`` its metrics; ``run.frames``,
        ``run.wall_s``, ``run.solve`` say where the run is). A sweep reports to Ray Tune
        here; an exception raised in it stops the run like any other error.
    hooks : sequence of Hook
        More parts of the run, called after its own at every stage
        (:mod:`torchrl_pc.training.hooks`: e.g. a custom early stop); each hook's state is
        in the checkpoint under its name.

    Returns
    -------
    dict
        The summary; ``stop_reason`` is ``solved``, ``total_frames``,
        ``max_wall_time_s`` or the reason a hook's ``should_stop`` gave.

    Raises
    ------
    TrainingInterrupted
        SIGINT or SIGTERM stopped the run, after it saved (its ``summary`` says
        ``stop_reason: "interrupted"`` and names the ``signal``).
    ValueError
        A bad config value, or a ``resume`` / ``init_from`` path that holds no
        readable checkpoint fitting this run.
    TrainingDiverged
        A loss, Q-value or network became non-finite.
    """
    cfg = _config(cfg, run_dir)
    start = frames_done(cfg.resume) if cfg.resume else 0
    _say_total(cfg, start)
    if start >= cfg.collector.total_frames and (summary := _summary_at(cfg, start)) is not None:
        return summary  # a resume with nothing left to train
    hooks = [*hooks, *([] if on_eval is None else [EvalCallback(on_eval)])]
    run = TrainingRun(cfg, run_dir, hooks=hooks)
    try:
        return _loop(run, progress=progress)
    finally:
        run.close()


def _loop(run: TrainingRun, *, progress: bool) -> dict:
    """Algorithm 1 on a built run, until a stop; then its summary (or the error raised)."""
    cfg = run.cfg
    total = cfg.collector.total_frames
    bar = tqdm(total=total, initial=run.frames, disable=not progress, unit="frame", desc="ddpg")
    stop_reason = "total_frames"
    with StopOnSignal() as signals:
        try:
            while run.frames < total:
                if signals.requested:
                    stop_reason = "interrupted"
                    break
                batch = run.collect()  # the behaviour policy on the plants, into the replay
                run.update(cfg.collector.updates_per_batch)  # critic, actor, priorities, targets
                bar.update(batch.numel())
                if run.eval_due:
                    _show(bar, run.evaluate(), run)  # the solved criterion; may keep the policy
                if (reason := run.stop_reason()) is not None:  # solved, out of time, a hook's
                    stop_reason = reason
                    break
                run.end_batch()  # a periodic checkpoint
            run.checkpoint()
        except TrainingDiverged as err:
            run.write_failure("diverged", err)
            raise
        except Exception as err:
            run.write_failure("error", err)
            raise
        finally:
            bar.close()
        if stop_reason != "interrupted":
            return run.finish(stop_reason)
        raise TrainingInterrupted(run.finish(stop_reason, signal=signals.signal_name), run.run_dir)


def _config(cfg, run_dir) -> TrainConfig:
    """The validated config: with ``resume``, the checkpoint's own with the given keys on
    top (only :data:`~torchrl_pc.training.resume.RESUMABLE` ones may change)."""
    if isinstance(cfg, DictConfig):
        cfg = OmegaConf.to_container(cfg, resolve=True)
    checked = make_config(cfg)  # the given values, before any checkpoint is read
    if not checked.resume:
        return checked
    given = cfg.to_dict() if isinstance(cfg, TrainConfig) else dict(cfg)
    return resumed_config(checked.resume, {**given, "run_dir": str(run_dir)})


def _say_total(cfg: TrainConfig, start: int) -> None:
    """Warn where ``collector.total_frames`` is far from what the run collects: less than
    the one whole batch it collects, or (a resume) no more than the frames already done."""
    c = cfg.collector
    if c.total_frames <= start:
        warnings.warn(
            f"collector.total_frames={c.total_frames}: the run at resume={cfg.resume} has "
            f"collected {start} frames already, nothing to train (give a larger total to "
            "extend it)",
            stacklevel=3,
        )
    elif c.total_frames - start < c.frames_per_batch:
        warnings.warn(
            f"collector.total_frames={c.total_frames} is less than one batch of "
            f"collector.frames_per_batch={c.frames_per_batch}: the run collects "
            f"{start + c.frames_per_batch} frames",
            stacklevel=3,
        )


def _summary_at(cfg: TrainConfig, frames: int) -> dict | None:
    """The resumed run's ``summary.json`` if it was written at ``frames`` (else None)."""
    try:
        summary = json.loads((resume_dir(cfg.resume) / "summary.json").read_text())
    except (OSError, ValueError):
        return None
    same = summary.get("total_frames") == frames and summary.get("stop_reason") != "interrupted"
    return summary if same else None


def _show(bar, result: dict, run: TrainingRun) -> None:
    m = result["summary"]
    bar.set_postfix(
        updates=run.updates,
        settled=f"{m['settled_fraction']:.2f}",
        iae=f"{m['mean_iae']:.2f}",
        solved=result["solved"],
    )
