"""A training run as phases: :class:`TrainingRun` builds the blocks once, then
``collect``, ``update(n)``, ``evaluate``, ``checkpoint`` and ``finish`` are the
steps :func:`torchrl_pc.training.loop.train` calls in the order of Algorithm 1.

Everything a run owns is in :meth:`TrainingRun.state_dict` (networks, targets,
optimisers, replay and priorities, env, collector, RNGs, counters, solve
history), so a checkpoint taken between two batches resumes bit-exactly.

Divergence is caught where it starts: every update's losses and Q-values, and the
networks after every batch, must be finite, else :class:`TrainingDiverged` names the
update and the last good checkpoint; a non-finite network is never checkpointed,
exported or put on a plant.
"""

from __future__ import annotations

import contextlib
import copy
import math
import time
from pathlib import Path

import torch
from omegaconf import OmegaConf
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModule, TensorDictSequential
from torchrl.envs.utils import ExplorationType, set_exploration_type
from torchrl.modules import RandomPolicy

from torchrl_pc.agents.ddpg import (
    NoiseSchedule,
    ddpg_update,
    make_agent,
    make_loss,
    make_target_updater,
)
from torchrl_pc.agents.networks import ActorNet
from torchrl_pc.agents.integral_trim import IntegralTrim, TrimmedActor, trim_settings
from torchrl_pc.evaluation.criterion import criterion_for
from torchrl_pc.evaluation.family_criterion import FamilyCriterion
from torchrl_pc.evaluation.plots import plot_responses
from torchrl_pc.training.builders import (
    make_collector,
    make_environment,
    make_family_from_config,
    make_optimizers,
    make_plant_from_config,
    make_replay_buffer,
)
from torchrl_pc.atomic import atomic_write_text
from torchrl_pc.training.checkpoint import load_checkpoint, save_checkpoint
from torchrl_pc.training.config import TrainConfig
from torchrl_pc.training.history import History
from torchrl_pc.run_record import (
    CONTROLLER_FILE,
    ONNX_FILE,
    POLICY_FILE,
    plant_record,
    write_summary,
)
from torchrl_pc.training.export import export_policy
from torchrl_pc.training.logging import finish_logger, log_figure, make_logger
from torchrl_pc.training.resume import check_resume_dir
from torchrl_pc.training.run_dir import RunDirectory
from torchrl_pc.training.solve import SolveTracker
from torchrl_pc.training.torchrl_state import (
    collector_carrier,
    load_replay_state_dict,
    replay_state_dict,
    set_collector_carrier,
)
from torchrl_pc.validation import ValidationError

__all__ = ["TrainingRun", "TrainingDiverged", "REPLAY_KEYS", "CONFIG_FILE"]

#: The run's config as built (YAML), written beside its checkpoint.
CONFIG_FILE = "config.yaml"

#: What a transition keeps in the replay memory.
REPLAY_KEYS = (
    "observation",
    "action",
    ("next", "observation"),
    ("next", "reward"),
    ("next", "done"),
    ("next", "terminated"),
)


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

    def __init__(self, cfg: TrainConfig, run_dir: str | Path):
        self.cfg = cfg
        self.run_dir = Path(run_dir)
        if cfg.resume:
            check_resume_dir(cfg.resume, self.run_dir)
        # The directory is this run's from the first write to close(); a failed start
        # leaves nothing (the plant, env and agent are built before it is claimed).
        self._claim = RunDirectory(self.run_dir, key="resume" if cfg.resume else "run_dir")
        self.collector = None
        try:
            self._build(cfg)
        except BaseException:
            if self.collector is not None:
                self.collector.shutdown()
            self._claim.release(failed_start=True)
            raise

    def _build(self, cfg: TrainConfig) -> None:
        torch.manual_seed(cfg.seed)
        self.plant = make_plant_from_config(cfg.plant)
        self.family = make_family_from_config(self.plant, cfg.plant)
        self.env = make_environment(
            self.plant, cfg.env, seed=cfg.seed, family=self.family, discount=cfg.loss.gamma
        )
        self.agent = make_agent(self.env, cfg.agent)
        self.loss = make_loss(
            self.agent,
            gamma=cfg.loss.gamma,
            loss_function=cfg.loss.loss_function,
            implementation=cfg.loss.implementation,
        )
        self.target_updater = make_target_updater(
            self.loss,
            kind=cfg.loss.target_update,
            tau=cfg.loss.tau,
            hard_every=cfg.loss.hard_every,
            implementation=cfg.loss.implementation,
        )
        self.opt_actor, self.opt_critic = make_optimizers(
            self.loss,
            actor_lr=cfg.optim.actor_lr,
            critic_lr=cfg.optim.critic_lr,
            critic_weight_decay=cfg.optim.critic_weight_decay,
        )
        self.replay = make_replay_buffer(cfg.replay, seed=cfg.seed)
        self.noise_schedule = NoiseSchedule(self.agent.noise, cfg.agent)
        self.criterion = (
            criterion_for(self.plant) if self.family is None else FamilyCriterion(self.family)
        )
        self.eval_env = self.criterion.make_env(self.plant, **self.env.observation_options)
        self.trim = cfg.eval.trim_for(
            self.plant, band_from=self.criterion.band_from, family=self.family
        )
        if cfg.collector.trim and self.trim is None:
            raise ValidationError(
                "collector.trim needs eval.trim_gain (the trim to collect with), and "
                f"eval.trim_gain={cfg.eval.trim_gain} gives none on plant {self.plant.name!r}: "
                "set it to a number"
            )
        # The trim's keyword arguments, once (the eval and the training env share the boxes).
        self.trim_kwargs = (
            None
            if self.trim is None
            else trim_settings(self.trim, self.eval_env.y_box, plant=self.plant)
        )
        self.deployed(self.agent.actor_net.action)  # a bad trim fails here, not at an evaluation
        self.trimmed_actor, collect_policy = self._collection_policy()
        self.solve = SolveTracker(keep=cfg.eval.keep)
        self.frames = self.updates = self.evals = 0
        self.next_eval = cfg.eval.every_frames
        self._claim.claim(new_run=not cfg.resume)  # nothing is written before this
        state = load_checkpoint(cfg.resume, key="resume") if cfg.resume else None
        if state is not None and "history_rows" not in state:
            raise _misfit("resume", cfg.resume, KeyError("history_rows (an older layout)"))
        self.history = History(
            self.run_dir / "history.csv",
            resume_rows=None if state is None else int(state["history_rows"]),
        )
        self.kept_actor: dict | None = None  # the weights finish() exports as policy.pt2
        self.last_metrics: dict | None = None
        self._elapsed = 0.0
        self.last_checkpoint: dict | None = None  # {"path", "frames", "updates"} once written

        self._t0 = time.perf_counter()  # wall time counts the prefill on (not the building)
        if state is None:
            if cfg.init_from:  # online re-learning: a trained run's networks and targets
                self._init_networks(cfg.init_from)
            self.prefill()
        self.agent.actor_net.eval()
        self.collector = make_collector(
            self.env, collect_policy, frames_per_batch=cfg.collector.frames_per_batch
        )
        if state is not None:  # after the collector: it resets the env and draws on creation
            self._load_resumed(state, cfg.resume)
        self._checkpointed_at = (self.evals, time.perf_counter())
        self._batches = None
        self.logger = make_logger(cfg.logger, self.run_dir, cfg.to_dict())
        atomic_write_text(self.run_dir / CONFIG_FILE, OmegaConf.to_yaml(self._config_as_built()))

    # ------------------------------------------------------------------ building
    def _collection_policy(self):
        """The behaviour policy: the actor with exploration, inside the trim if asked."""
        if not self.cfg.collector.trim:
            return None, self.agent.policy
        trimmed = TrimmedActor(
            self.agent.actor_net,
            self.env.observation_layout,
            **self.trim_kwargs,
        )
        module = TensorDictModule(trimmed, in_keys=["observation", "is_init"], out_keys=["action"])
        return trimmed, TensorDictSequential(module, self.agent.noise)

    def _init_networks(self, source) -> None:
        """Load actor, critic and their targets from the checkpoint of a trained run."""
        ck = load_checkpoint(source, key="init_from")
        try:
            self.agent.actor_net.load_state_dict(ck["actor"])
            self.agent.critic_net.load_state_dict(ck["critic"])
            self.loss.load_state_dict(ck["loss"])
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

    def _controller_spec(self) -> dict:
        """What ``controller.onnx`` holds besides the actor: the observation layout, the
        input bounds and the trim (:func:`~torchrl_pc.training.export.export_controller`)."""
        env = self.eval_env
        return {
            "layout": env.observation_layout,
            "u_low": env.u_box.low,
            "u_high": env.u_box.high,
            "trim_kwargs": self.trim_kwargs,
        }

    def deployed(self, action_fn):
        """The controller the criterion judges: the actor, inside the trim when configured."""
        if self.trim is None:
            return action_fn
        return IntegralTrim(
            action_fn,
            self.eval_env.observation_layout,
            **self.trim_kwargs,
        )

    # ------------------------------------------------------------------ phases
    @property
    def wall_s(self) -> float:
        return time.perf_counter() - self._t0

    def prefill(self) -> None:
        """Algorithm 1, line 2: fill the replay memory with a random policy."""
        n = self.cfg.collector.init_random_frames
        if n <= 0:
            return
        env = make_environment(
            self.plant,
            self.cfg.env,
            seed=self.cfg.seed + 10_000,
            family=self.family,
            discount=self.cfg.loss.gamma,
        )
        with torch.no_grad():
            data = env.rollout(
                math.ceil(n / env.n_envs),
                RandomPolicy(env.action_spec),
                break_when_any_done=False,
            )
        self.replay.extend(data.reshape(-1).select(*REPLAY_KEYS))

    def collect(self) -> TensorDictBase:
        """One batch from the plants into the replay memory.

        Exploration and the PER exponent follow the frames collected before the batch:
        the batch is collected, and the updates after it sample, at their annealed values.
        """
        sigma = self.noise_schedule.update(self.frames)
        r = self.cfg.replay
        if r.prioritized:
            frac = min(self.frames / r.beta_anneal_frames, 1.0)
            self.replay.sampler.beta = r.beta + frac * (r.beta_end - r.beta)
        with set_exploration_type(ExplorationType.RANDOM):
            if self._batches is None:
                self._batches = iter(self.collector)
            data = next(self._batches)
        self.frames += data.numel()
        self.replay.extend(data.reshape(-1).select(*REPLAY_KEYS))
        self.history.open_row(
            frames=self.frames,
            updates=self.updates,
            wall_s=round(self.wall_s, 4),
            train_reward=float(data["next", "reward"].mean()),
            sigma=sigma,
        )
        return data

    def update(self, n: int) -> TensorDictBase | None:
        """``n`` DDPG updates: sample, :func:`ddpg_update`, priorities, target networks.

        Returns the last update's losses (None when ``n`` is 0).
        """
        actor, critic = self.agent.actor_net, self.agent.critic_net
        actor.train(), critic.train()
        out = None
        for _ in range(n):
            batch = self.replay.sample()
            out = ddpg_update(
                self.loss,
                batch,
                opt_actor=self.opt_actor,
                opt_critic=self.opt_critic,
                grad_clip=self.cfg.optim.grad_clip,
            )
            self._check_losses(out)  # before a non-finite priority or target spreads it
            if self.cfg.replay.prioritized:
                self.replay.update_tensordict_priority(batch)
            self.target_updater.step()
            self.updates += 1
        actor.eval(), critic.eval()
        self._check_networks()  # before the actor acts on a plant again
        if out is not None:
            self.history.update(
                updates=self.updates,
                loss_value=out["loss_value"].item(),
                loss_actor=out["loss_actor"].item(),
            )
        self._log_batch()
        return out

    @property
    def eval_due(self) -> bool:
        return self.frames >= self.next_eval

    def evaluate(self) -> dict:
        """The solved criterion on the deployed actor; may keep it as the exported policy.

        At the first solve both learning rates are scaled by ``optim.lr_after_solve``
        and exploration is capped at ``eval.sigma_after_solve`` (if set).
        """
        self.next_eval += self.cfg.eval.every_frames
        self.evals += 1
        with self._eval_weights():  # the live actor, or the target actor's weights in it
            result = self.criterion.evaluate(
                self.deployed(self.agent.actor_net.action), self.plant, env=self.eval_env
            )
            m = self.last_metrics = dict(result["summary"])
            verdict = self.solve.observe(
                solved=result["solved"],
                settled_fraction=m["settled_fraction"],
                iae=m["mean_iae"],
                frames=self.frames,
                updates=self.updates,
                wall_s=self.wall_s,
            )
            if verdict.keep:
                self._keep_policy()
        if verdict.first_solve:
            for opt in (self.opt_actor, self.opt_critic):  # protect what meets the spec
                for group in opt.param_groups:
                    group["lr"] *= self.cfg.optim.lr_after_solve
            self.noise_schedule.limit(self.cfg.eval.sigma_after_solve)
        self.history.update(**{f"eval_{k}": float(v) for k, v in m.items()})
        self._log_evaluation(result)
        return result

    @property
    def done_solving(self) -> bool:
        """Solved, and the evaluations asked for after the first solve are done."""
        e = self.cfg.eval
        return (
            e.stop_when_solved
            and self.solve.solved
            and self.solve.evals_after_solve >= e.evals_after_solve
        )

    @property
    def out_of_time(self) -> bool:
        limit = self.cfg.eval.max_wall_time_s
        return limit is not None and self.wall_s > limit

    @property
    def checkpoint_due(self) -> bool:
        """``checkpoint.every_evals`` evaluations or ``checkpoint.every_s`` seconds since the
        last checkpoint."""
        c = self.cfg.checkpoint
        evals, t = self._checkpointed_at
        return (c.every_evals > 0 and self.evals - evals >= c.every_evals) or (
            c.every_s > 0 and time.perf_counter() - t >= c.every_s
        )

    def checkpoint(self) -> Path:
        """Write ``checkpoint.pt`` atomically (``history.csv`` up to date); returns its path.

        Raises :class:`TrainingDiverged` instead of saving a non-finite network.
        """
        self._check_networks()
        path = self.run_dir / "checkpoint.pt"
        save_checkpoint(path, self.state_dict())
        self.history.flush()
        self.last_checkpoint = {"path": str(path), "frames": self.frames, "updates": self.updates}
        self._checkpointed_at = (self.evals, time.perf_counter())
        return path

    def write_failure(self, stop_reason: str, err: BaseException) -> dict:
        """``summary.json`` for a run that stopped on an error: what, where, what is left."""
        summary = {
            "solved": self.solve.solved,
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
        if self.kept_actor is not None:  # finite: checked when kept
            export_policy(self._kept_actor(), self.run_dir, controller=self._controller_spec())
            summary["policy"] = {
                "path": POLICY_FILE,
                "onnx": ONNX_FILE,
                "controller": CONTROLLER_FILE,
                **self.solve.kept,
            }
        write_summary(self.run_dir, summary)
        return summary

    def finish(self, stop_reason: str, *, signal: str | None = None) -> dict:
        """Export the kept policy, evaluate it, write ``response.png`` and ``summary.json``.

        ``signal`` names the signal that interrupted the run (``stop_reason="interrupted"``).
        """
        if self.kept_actor is None:  # never evaluated: evaluate and export the final policy
            final = self.criterion.evaluate(
                self.deployed(self.agent.actor_net.action), self.plant, env=self.eval_env
            )
            self.last_metrics = dict(final["summary"])
            self.solve.kept = {
                "frames": self.frames,
                "solved": final["solved"],
                "iae": self.last_metrics["mean_iae"],
            }
            self._keep_policy()
        actor = self._kept_actor()
        # policy.pt2, policy.onnx and controller.onnx (the deployed controller)
        export_policy(actor, self.run_dir, controller=self._controller_spec())
        policy_eval = self.criterion.evaluate(
            self.deployed(actor.action), self.plant, env=self.eval_env
        )
        fig = plot_responses(
            {"ddpg": policy_eval["traj"]},
            plant=self.plant,
            title=f"{POLICY_FILE} on the {self.criterion.name} criterion",
        )
        fig.savefig(self.run_dir / "response.png", dpi=110)
        summary = self._summary(stop_reason, policy_eval["summary"])
        if signal is not None:
            summary["signal"] = signal
        write_summary(self.run_dir, summary)
        if self.logger is not None:
            for k in ("solved", "wall_time_s", "frames", "updates"):
                self.logger.log_scalar(f"summary/{k}", float(summary[k]), self.frames)
            finish_logger(self.logger)
        return summary

    def close(self) -> None:
        """Stop the collector and release the run directory."""
        try:
            self.collector.shutdown()
        finally:
            self._claim.release()

    # ------------------------------------------------------------------ state
    def state_dict(self) -> dict:
        """Everything the run owns, as tensors and plain containers (``weights_only``)."""
        self._elapsed = self.wall_s
        return {
            "actor": self.agent.actor_net.state_dict(),
            "critic": self.agent.critic_net.state_dict(),
            "loss": self.loss.state_dict(),
            "opt_actor": self.opt_actor.state_dict(),
            "opt_critic": self.opt_critic.state_dict(),
            "updater_counter": int(getattr(self.target_updater, "counter", 0)),
            "replay": replay_state_dict(self.replay),
            "env": self.env.state_tensors(),
            "eval_env_rng": self.eval_env.get_rng_state(),
            "carrier": collector_carrier(self.collector).to_dict(),
            "trim_state": None if self.trimmed_actor is None else self.trimmed_actor.state,
            "rng": torch.get_rng_state(),
            "counters": {
                "frames": self.frames,
                "updates": self.updates,
                "evals": self.evals,
                "next_eval": self.next_eval,
                "elapsed_s": self._elapsed,
                "last_metrics": self.last_metrics,
                "sigma_cap": self.noise_schedule.cap,
            },
            "solve": self.solve.state_dict(),
            "best_actor": self.kept_actor,
            "config": self._config_as_built(),
            "history_rows": self.history.rows_written,
        }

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

    def load_state_dict(self, state: dict) -> None:
        """Restore :meth:`state_dict` into a run built with the same config."""
        self.agent.actor_net.load_state_dict(state["actor"])
        self.agent.critic_net.load_state_dict(state["critic"])
        self.loss.load_state_dict(state["loss"])
        self.opt_actor.load_state_dict(state["opt_actor"])
        self.opt_critic.load_state_dict(state["opt_critic"])
        if hasattr(self.target_updater, "counter"):
            self.target_updater.counter = int(state["updater_counter"])
        load_replay_state_dict(self.replay, state["replay"])
        self.env.load_state_tensors(state["env"])
        self.eval_env.set_rng_state(state["eval_env_rng"])
        set_collector_carrier(self.collector, state["carrier"])
        if self.trimmed_actor is not None:
            self.trimmed_actor.state = state["trim_state"]
        torch.set_rng_state(state["rng"])
        c = state["counters"]
        self.frames, self.updates, self.evals = c["frames"], c["updates"], c["evals"]
        self.next_eval, self._elapsed = c["next_eval"], c["elapsed_s"]
        self.last_metrics = c["last_metrics"]
        self.solve.load_state_dict(state["solve"])
        self.noise_schedule.limit(c["sigma_cap"])
        self.kept_actor = state["best_actor"]
        self._t0 = time.perf_counter() - self._elapsed

    # ------------------------------------------------------------------ helpers
    def _eval_weights(self):
        """Evaluate (and export) the live actor, or the slowly moving target actor."""
        if self.cfg.eval.policy == "target":
            return self.loss.target_actor_network_params.to_module(self.agent.actor)
        return contextlib.nullcontext()

    def _check_losses(self, out: TensorDictBase) -> None:
        keys = [k for k in _WATCHED if k in out.keys()]
        values = torch.stack([out[k].detach().float().reshape(()) for k in keys])
        if not torch.isfinite(values).all():
            bad = [k for k, v in zip(keys, values.tolist(), strict=True) if not math.isfinite(v)]
            raise self._diverged(f"non-finite {', '.join(bad)}", update=self.updates + 1)

    def _check_networks(self) -> None:
        for name, t in self.loss.state_dict().items():  # actor, critic and both targets
            if t.is_floating_point() and not torch.isfinite(t).all():
                raise self._diverged(f"non-finite network entry {name}", update=self.updates)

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

    def _keep_policy(self) -> None:
        """Remember the current actor's weights as the policy to export at the end."""
        self._check_networks()
        self.kept_actor = copy.deepcopy(self.agent.actor_net.state_dict())

    def _kept_actor(self) -> ActorNet:
        """The kept weights in a copy of the actor (eval mode)."""
        actor = copy.deepcopy(self.agent.actor_net)
        actor.load_state_dict(self.kept_actor)
        return actor.eval()

    def _log_batch(self) -> None:
        if self.logger is None or self.history.last is None:
            return
        row = self.history.last
        for k in ("train_reward", "loss_value", "loss_actor", "sigma", "updates"):
            if k in row:
                self.logger.log_scalar(f"train/{k}", row[k], self.frames)

    def _log_evaluation(self, result: dict) -> None:
        if self.logger is None:
            return
        for k, v in result["summary"].items():
            self.logger.log_scalar(f"eval/{k}", float(v), self.frames)
        every = self.cfg.eval.figure_every
        if result["solved"] or self.evals % every == 1 or every == 1:
            fig = plot_responses(
                {"ddpg": result["traj"]},
                plant=self.plant,
                title=f"frames {self.frames}",
            )
            log_figure(self.logger, "eval/response", fig, self.frames, self.run_dir)

    def _summary(self, stop_reason: str, policy_metrics: dict) -> dict:
        s, env = self.solve, self.env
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
                "path": POLICY_FILE,
                "onnx": ONNX_FILE,
                "controller": CONTROLLER_FILE,
                **(s.kept or {}),
                "metrics": policy_metrics,
            },
            "plant": plant_record(self.plant, env.u_box, env.y_box),
            "observation_layout": {k: [v.start, v.stop] for k, v in env.observation_layout.items()},
            "family": None if self.family is None else self.family.describe(),
            "criterion": self.criterion.name,
            "eval_env": env.observation_options,
            "trim": self.trim,
        }


#: Loss entries that must stay finite (TorchRL's DDPGLoss outputs).
_WATCHED = ("loss_value", "loss_actor", "pred_value_max", "target_value_max")


def _misfit(key: str, source, err: Exception, hint: str = "") -> ValidationError:
    return ValidationError(
        f"{key}={source}: its checkpoint does not fit this run's observation and action "
        f"layout, network sizes or replay settings (train with the same env, agent and replay "
        f"sections){hint}: {type(err).__name__}: {str(err).splitlines()[0][:300]}"
    )
