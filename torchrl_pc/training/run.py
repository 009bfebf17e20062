r"""A training run made of parts that own their state: :class:`TrainingRun` builds them once,
then ``collect``, ``update(n)``, ``evaluate``, ``checkpoint`` and ``finish`` are the steps
:func:`torchrl_pc.training.loop.train` calls in the order of Algorithm 1, and the run's
hooks (:mod:`torchrl_pc.training.hooks`) are called at each step's stage.

The parts: the :class:`~torchrl_pc.training.learner.Learner` (loss, optimisers, target
networks, replay), the :class:`~torchrl_pc.training.collection.Collection` (env, behaviour
policy, exploration, collector), the :class:`~torchrl_pc.training.judge.Judge` (criterion,
evaluation env, deployed controller) and the hooks (solve monitor, wall clock, metrics,
checkpointer, and any the caller adds). The run's checkpoint is the union of their
``state_dict``\ s (each part's :attr:`STATE_KEYS`, the hooks' under ``hooks``) and its own
counters and RNG, so a checkpoint taken between two batches resumes bit-exactly.
"""

from __future__ import annotations

import contextlib
import copy
import time
from collections.abc import Sequence
from pathlib import Path

import torch
from omegaconf import OmegaConf
from tensordict import TensorDictBase

from torchrl_pc.agents.ddpg import make_agent
from torchrl_pc.agents.networks import ActorNet
from torchrl_pc.atomic import atomic_write_text
from torchrl_pc.evaluation.plots import plot_responses
from torchrl_pc.run_record import (
    CONTROLLER_FILE,
    ONNX_FILE,
    POLICY_FILE,
    plant_record,
    write_summary,
)
from torchrl_pc.training.builders import (
    make_environment,
    make_family_from_config,
    make_plant_from_config,
)
from torchrl_pc.training.checkpoint import load_checkpoint, save_checkpoint, upgrade_checkpoint
from torchrl_pc.training.collection import Collection
from torchrl_pc.training.config import TrainConfig
from torchrl_pc.training.export import export_policy
from torchrl_pc.training.hooks import (
    Checkpointer,
    Hook,
    Hooks,
    MetricsLogger,
    SolveMonitor,
    WallClockLimit,
)
from torchrl_pc.training.judge import Judge
from torchrl_pc.training.learner import REPLAY_KEYS, Learner, NonFinite
from torchrl_pc.training.resume import check_resume_dir
from torchrl_pc.training.run_dir import RunDirectory
from torchrl_pc.validation import ValidationError

__all__ = ["TrainingRun", "TrainingDiverged", "REPLAY_KEYS", "CONFIG_FILE"]

#: The run's config as built (YAML), written beside its checkpoint.
CONFIG_FILE = "config.yaml"


class TrainingDiverged(RuntimeError):
    """A loss, Q-value or network parameter became non-finite: the run stopped there."""


class TrainingRun:
    """One DDPG run of a validated :class:`TrainConfig`, writing into ``run_dir``.

    Parameters
    ----------
    cfg : TrainConfig
        From :func:`torchrl_pc.training.config.make_config`. With ``cfg.resume`` the
        run continues from that checkpoint; with ``cfg.init_from`` it starts from a
        trained run's networks.
    run_dir : path
        Where ``checkpoint.pt``, ``history.csv``, ``config.yaml``, ``policy.pt2`` /
        ``policy.onnx`` (the kept actor, exported by :meth:`finish`) and ``summary.json``
        go. Claimed (:class:`~torchrl_pc.training.run_dir.RunDirectory`) from before the
        first write to :meth:`close`: a directory another run holds, or (a new run) one that
        holds a run already, is refused; with ``resume`` it must be the resumed run's.
    hooks : sequence of Hook
        Called after the run's own at every stage (:mod:`torchrl_pc.training.hooks`).

    Examples
    --------
    >>> import tempfile
    >>> from torchrl_pc.training.config import make_config
    >>> cfg = make_config({"logger": {"backend": "none"}, "collector": {"init_random_frames": 256}})
    >>> run = TrainingRun(cfg, tempfile.mkdtemp())
    >>> batch = run.collect()
    >>> run.frames, run.update(2)["loss_value"].shape
    (256, torch.Size([]))
    >>> run.close()
    """

    def __init__(self, cfg: TrainConfig, run_dir: str | Path, *, hooks: Sequence[Hook] = ()):
        self.cfg = cfg
        self.run_dir = Path(run_dir)
        if cfg.resume:
            check_resume_dir(cfg.resume, self.run_dir)
        # The directory is this run's from the first write to close(); a failed start
        # leaves nothing (the plant, env and agent are built before it is claimed).
        self._claim = RunDirectory(self.run_dir, key="resume" if cfg.resume else "run_dir")
        self.collection = None
        try:
            self._build(cfg, hooks)
        except BaseException:
            if self.collection is not None:
                self.collection.close()
            self._claim.release(failed_start=True)
            raise

    def _build(self, cfg: TrainConfig, hooks: Sequence[Hook]) -> None:
        torch.manual_seed(cfg.seed)
        self.plant = make_plant_from_config(cfg.plant)
        self.family = make_family_from_config(self.plant, cfg.plant)
        env = make_environment(
            self.plant, cfg.env, seed=cfg.seed, family=self.family, discount=cfg.loss.gamma
        )
        self.agent = make_agent(env, cfg.agent)
        self.learner = Learner(self.agent, cfg)
        self.judge = Judge(
            self.plant, self.family, cfg, observation_options=env.observation_options
        )
        self.judge.deployed(self.agent.actor_net.controller())  # a bad trim fails here, not later
        self.collection = Collection(env, self.agent, cfg, trim_kwargs=self.judge.trim_kwargs)
        self.solve = SolveMonitor(cfg)
        self.hooks = Hooks(
            [self.solve, WallClockLimit(cfg.eval.max_wall_time_s), MetricsLogger(cfg),
             Checkpointer(cfg), *hooks]
        )  # fmt: skip
        self.frames = self.updates = self.evals = 0
        self.next_eval = cfg.eval.every_frames
        self.last_metrics: dict | None = None
        self.last_checkpoint: dict | None = None  # {"path", "frames", "updates"} once written
        self._elapsed = 0.0
        self._claim.claim(new_run=not cfg.resume)  # nothing is written before this
        state = None
        if cfg.resume:
            try:
                state = upgrade_checkpoint(load_checkpoint(cfg.resume, key="resume"))
            except KeyError as err:
                raise _misfit("resume", cfg.resume, err) from err
        self._t0 = time.perf_counter()  # wall time counts the prefill on (not the building)
        if state is None:
            if cfg.init_from:  # online re-learning: a trained run's networks and targets
                self._init_networks(cfg.init_from)
            self.prefill()
        self.collection.start()
        if state is not None:  # after the collector: it resets the env and draws on creation
            self._load_resumed(state, cfg.resume)
        self.hooks.call("on_start", self)
        atomic_write_text(self.run_dir / CONFIG_FILE, OmegaConf.to_yaml(self._config_as_built()))

    # ------------------------------------------------------------------ building
    def _init_networks(self, source) -> None:
        """Load actor, critic and their targets from the checkpoint of a trained run."""
        ck = load_checkpoint(source, key="init_from")
        try:
            self.learner.load_networks(ck)
        except RuntimeError as err:
            raise _misfit("init_from", source, err, self._history_hint(ck)) from err

    def _load_resumed(self, state: dict, source) -> None:
        try:
            self.load_state_dict(state)
        except (RuntimeError, KeyError, ValueError) as err:
            raise _misfit("resume", source, err, self._history_hint(state)) from err
        self.last_checkpoint = {
            "path": str(self.run_dir / "checkpoint.pt"),
            "frames": self.frames,
            "updates": self.updates,
        }

    # ------------------------------------------------------------------ parts
    @property
    def env(self):
        """The training env of N plants (the collection's)."""
        return self.collection.env

    # ------------------------------------------------------------------ phases
    @property
    def wall_s(self) -> float:
        return time.perf_counter() - self._t0

    def prefill(self) -> None:
        """Algorithm 1, line 2: fill the replay memory with a random policy (a new run's
        build does it)."""
        if (data := self.collection.prefill(self.plant, self.family)) is not None:
            self.learner.extend(data)

    def collect(self) -> TensorDictBase:
        """One batch from the plants into the replay memory.

        Exploration and the PER exponent follow the frames collected before the batch:
        the batch is collected, and the updates after it sample, at their annealed values.
        """
        self.learner.anneal(self.frames)
        data = self.collection.collect(self.frames)
        self.frames += data.numel()
        self.learner.extend(data)
        self.hooks.call("on_collect", self, data)
        return data

    def update(self, n: int) -> TensorDictBase | None:
        """``n`` DDPG updates (:meth:`Learner.update`); returns the last one's losses (None
        when ``n`` is 0). Raises :class:`TrainingDiverged` at a non-finite loss or network."""
        try:
            out = self.learner.update(n)
        except NonFinite as err:
            raise self._diverged(err.what, update=self.updates + err.index) from None
        self.updates += n
        self.hooks.call("on_update", self, out)
        return out

    @property
    def eval_due(self) -> bool:
        return self.frames >= self.next_eval

    def evaluate(self) -> dict:
        """The solved criterion on the deployed actor; the hooks see the verdict with the
        evaluated weights in the actor (the solve monitor may keep them)."""
        self.next_eval += self.cfg.eval.every_frames
        self.evals += 1
        with self._eval_weights():  # the live actor, or the target actor's weights in it
            result = self.judge.evaluate(self.agent.actor_net.controller())
            self.last_metrics = dict(result["summary"])
            self.hooks.call("on_evaluate", self, result)
        return result

    def stop_reason(self) -> str | None:
        """Why the run should stop now (the first hook's reason), or None."""
        return self.hooks.stop_reason(self)

    def end_batch(self) -> None:
        """The batch is done and the run goes on (the checkpointer may checkpoint)."""
        self.hooks.call("on_batch_end", self)

    def checkpoint(self) -> Path:
        """Write ``checkpoint.pt`` atomically (``history.csv`` up to date); returns its path.

        Raises :class:`TrainingDiverged` instead of saving a non-finite network.
        """
        self.check_networks()
        path = self.run_dir / "checkpoint.pt"
        save_checkpoint(path, self.state_dict())
        self.last_checkpoint = {"path": str(path), "frames": self.frames, "updates": self.updates}
        self.hooks.call("on_checkpoint", self, path)
        return path

    def write_failure(self, stop_reason: str, err: BaseException) -> dict:
        """``summary.json`` for a run that stopped on an error: what, where, what is left."""
        summary = {
            "solved": self.solve.tracker.solved,
            "stop_reason": stop_reason,
            "error": f"{type(err).__name__}: {err}",
            "total_frames": self.frames,
            "total_updates": self.updates,
            "total_wall_time_s": self.wall_s,
            "evaluations": self.evals,
            "last_eval": self.last_metrics,
            "last_checkpoint": self.last_checkpoint,
            "policy": None,
        }
        if self.solve.kept_actor is not None:  # finite: checked when kept
            summary["policy"] = self._export(self._kept_actor()) | self.solve.tracker.kept
        write_summary(self.run_dir, summary)
        return summary

    def finish(self, stop_reason: str, *, signal: str | None = None) -> dict:
        """Export the kept policy, evaluate it, write ``response.png`` and ``summary.json``.

        ``signal`` names the signal that interrupted the run (``stop_reason="interrupted"``).
        """
        if self.solve.kept_actor is None:  # never evaluated: evaluate and export the final policy
            final = self.judge.evaluate(self.agent.actor_net.controller())
            self.last_metrics = dict(final["summary"])
            self.solve.tracker.kept = {
                "frames": self.frames,
                "solved": final["solved"],
                "iae": self.last_metrics["mean_iae"],
            }
            self.solve.keep(self)
        actor = self._kept_actor()
        files = self._export(actor)
        policy_eval = self.judge.evaluate(actor.controller())
        fig = plot_responses(
            {"ddpg": policy_eval["traj"]},
            plant=self.plant,
            title=f"{POLICY_FILE} on the {self.judge.name} criterion",
        )
        fig.savefig(self.run_dir / "response.png", dpi=110)
        summary = self._summary(stop_reason, policy_eval["summary"], files)
        if signal is not None:
            summary["signal"] = signal
        write_summary(self.run_dir, summary)
        self.hooks.call("on_finish", self, summary)
        return summary

    def close(self) -> None:
        """Stop the collector and release the run directory."""
        try:
            self.collection.close()
        finally:
            self._claim.release()

    # ------------------------------------------------------------------ state
    def state_dict(self) -> dict:
        """Everything the run owns, as tensors and plain containers (``weights_only``): its
        parts' entries, the hooks' under ``hooks``, its counters, RNG and config."""
        self._elapsed = self.wall_s
        state = {}
        for part in (self.learner, self.collection, self.judge):
            state.update(part.state_dict())
        return state | {
            "hooks": self.hooks.state_dict(),
            "rng": torch.get_rng_state(),
            "counters": {
                "frames": self.frames,
                "updates": self.updates,
                "evals": self.evals,
                "next_eval": self.next_eval,
                "elapsed_s": self._elapsed,
                "last_metrics": self.last_metrics,
            },
            "config": self._config_as_built(),
        }

    def load_state_dict(self, state: dict) -> None:
        """Restore :meth:`state_dict` into a run built with the same config."""
        for part in (self.learner, self.collection, self.judge):
            part.load_state_dict(state)
        self.hooks.load_state_dict(state["hooks"])
        torch.set_rng_state(state["rng"])
        c = state["counters"]
        self.frames, self.updates, self.evals = c["frames"], c["updates"], c["evals"]
        self.next_eval, self._elapsed = c["next_eval"], c["elapsed_s"]
        self.last_metrics = c["last_metrics"]
        self._t0 = time.perf_counter() - self._elapsed

    def _history_hint(self, state: dict) -> str:
        """How to rebuild a checkpoint's observation when its histories differ from this run's
        (a checkpoint of a release whose ``env.observation=auto`` sized it differently)."""
        env = state.get("env") or {}
        if "y_hist" not in env or "u_hist" not in env:
            return ""
        d_y, d_u = env["y_hist"].shape[1], env["u_hist"].shape[1]
        if (d_y, d_u) == (self.env.history_y, self.env.history_u):
            return ""
        return (
            f"; its env observed {d_y} past outputs and {d_u} past inputs, this run's "
            f"{self.env.history_y} and {self.env.history_u} (checkpoints from before "
            f"env.observation=auto doubled its window: add env.observation=manual "
            f"env.history_y={d_y} env.history_u={d_u})"
        )

    def _config_as_built(self) -> dict:
        """The run's config with its observation pinned to the histories the env was built
        with (``env.observation=manual``), so that a resume rebuilds the same env even where a
        later release's ``auto`` sizes the observation differently."""
        cfg = self.cfg.to_dict()
        cfg["env"].update(
            observation="manual", history_y=self.env.history_y, history_u=self.env.history_u
        )
        return cfg

    # ------------------------------------------------------------------ helpers
    def check_networks(self) -> None:
        """Raise :class:`TrainingDiverged` if a network holds a non-finite entry."""
        try:
            self.learner.check_networks()
        except NonFinite as err:
            raise self._diverged(err.what, update=self.updates) from None

    def _eval_weights(self):
        """Evaluate (and export) the live actor, or the slowly moving target actor."""
        if self.cfg.eval.policy == "target":
            return self.learner.loss.target_actor_network_params.to_module(self.agent.actor)
        return contextlib.nullcontext()

    def _diverged(self, what: str, *, update: int) -> TrainingDiverged:
        last = self.last_checkpoint
        if last is None:
            where = "no checkpoint was written before it (see checkpoint.every_evals)"
        else:
            where = (
                f"the last good checkpoint is {last['path']} (frames {last['frames']}, "
                f"updates {last['updates']})"
            )
        return TrainingDiverged(
            f"training diverged at update {update} (frames {self.frames}): {what}; {where}. "
            "Lower optim.actor_lr / optim.critic_lr or set optim.grad_clip, then resume from "
            "that checkpoint or start again."
        )

    def _kept_actor(self) -> ActorNet:
        """The kept weights in a copy of the actor (eval mode)."""
        actor = copy.deepcopy(self.agent.actor_net)
        actor.load_state_dict(self.solve.kept_actor)
        return actor.eval()

    def _export(self, actor: ActorNet) -> dict:
        """Write ``policy.pt2`` and, with ``export.onnx``, ``policy.onnx`` and
        ``controller.onnx`` (the deployed controller); the files as ``summary.json``'s
        ``policy`` entry names them (None: not written)."""
        onnx = self.cfg.export.onnx
        export_policy(actor, self.run_dir, controller=self.judge.controller_spec(), onnx=onnx)
        return {
            "path": POLICY_FILE,
            "onnx": ONNX_FILE if onnx else None,
            "controller": CONTROLLER_FILE if onnx else None,
        }

    def _summary(self, stop_reason: str, policy_metrics: dict, files: dict) -> dict:
        s, env = self.solve.tracker, self.env
        return {
            "solved": s.solved,
            "wall_time_s": s.first_wall_s if s.solved else self._elapsed,
            "frames": s.first_frames if s.solved else self.frames,
            "updates": s.first_updates if s.solved else self.updates,
            "total_frames": self.frames,
            "total_updates": self.updates,
            "total_wall_time_s": self._elapsed,
            "evaluations": self.evals,
            "stop_reason": stop_reason,
            "evals_after_solve": s.evals_after_solve,
            "stability": s.stability,
            "last_eval": self.last_metrics,
            "policy": {
                **files,
                **(s.kept or {}),
                "metrics": policy_metrics,
            },
            "plant": plant_record(self.plant, env.u_box, env.y_box),
            "observation_layout": {k: [v.start, v.stop] for k, v in env.observation_layout.items()},
            "family": None if self.family is None else self.family.describe(),
            "criterion": self.judge.name,
            "eval_env": env.observation_options,
            "trim": self.judge.trim,
        }


def _misfit(key: str, source, err: Exception, hint: str = "") -> ValidationError:
    return ValidationError(
        f"{key}={source}: its checkpoint does not fit this run's observation and action "
        f"layout, network sizes or replay settings (train with the same env, agent and replay "
        f"sections){hint}: {type(err).__name__}: {str(err).splitlines()[0][:300]}"
    )
