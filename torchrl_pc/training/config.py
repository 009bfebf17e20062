"""The typed training config: one dataclass per section, defaults and docs once.

Every key a recipe reads is a field here, with its default (the ``fast`` recipe,
tuned for wall time on a 2-core CPU) and one docstring line. The sections are
registered with hydra's ``ConfigStore`` as the schema ``train_schema``; the
recipe YAMLs and ``preset/*.yaml`` compose on top of it and only override
values, so every preset has every key and a misspelt key fails at composition.

:func:`make_config` turns a hydra ``DictConfig``, a plain mapping or a
:class:`TrainConfig` into a validated :class:`TrainConfig`: unknown keys, wrong
types, values out of range, unknown choices and inconsistent sections each
raise a ``ValueError`` naming the key as the user wrote it.

Examples
--------
>>> cfg = make_config({"env": {"num_envs": 8}, "collector": {"frames_per_batch": 64}})
>>> cfg.env.num_envs, cfg.loss.tau
(8, 0.002)
>>> make_config({"env": {"num_env": 8}})
Traceback (most recent call last):
...
torchrl_pc.validation.ValidationError: unknown key env.num_env; allowed in env: ...
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from typing import Any

from hydra.core.config_store import ConfigStore
from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import ConfigKeyError, OmegaConfBaseException

from torchrl_pc.agents.config import LOSS_IMPLEMENTATIONS, AgentConfig
from torchrl_pc.envs.config import EnvConfig
from torchrl_pc.plants.registry import PLANTS
from torchrl_pc.validation import (
    check_bounds,
    check_choice,
    check_coefficients,
    check_frames_per_batch,
    check_int,
    check_matrix,
    check_memory_fits,
    check_range,
)
from torchrl_pc.validation import ValidationError

__all__ = [
    "PlantConfig",
    "FamilyConfig",
    "TransferFunctionConfig",
    "StateSpaceConfig",
    "EnvConfig",
    "AgentConfig",
    "LossConfig",
    "OptimConfig",
    "ReplayConfig",
    "CollectorConfig",
    "EvalConfig",
    "CheckpointConfig",
    "ExportConfig",
    "LoggerConfig",
    "RelearnConfig",
    "TrainConfig",
    "make_config",
    "SCHEMA_NAME",
]

#: The name of the schema in hydra's ConfigStore (first in each recipe's defaults list).
SCHEMA_NAME = "train_schema"


@dataclass
class TransferFunctionConfig:
    """``plant.tf``: your own plant as a transfer function (SISO or ``[n_y][n_u]`` lists)."""

    num: Any = None
    """Numerator coefficients, highest power first (MIMO: nested ``[n_y][n_u][coeffs]``)."""
    den: Any = None
    """Denominator coefficients, as ``num``."""
    dt: float | None = None
    """Sample time of a discrete transfer function ..."""
    sample_time: float | None = None
    """... or the zero-order-hold sample time of a continuous one (give one of the two)."""

    def __post_init__(self):
        if self.num is None or self.den is None:
            raise ValidationError("plant.tf needs both num and den")
        _check_sampling("plant.tf", self.dt, self.sample_time)
        check_coefficients("plant.tf.num", self.num)
        check_coefficients("plant.tf.den", self.den, denominator=True)
        if not any(_leaves(self.num)):
            raise ValidationError(
                f"plant.tf.num={self.num!r}: all zeros, the inputs do not move the outputs"
            )


@dataclass
class StateSpaceConfig:
    """``plant.ss``: your own plant in state space, e.g. a first-principles linearisation
    (``x+ = A x + B u, y = C x + D u`` for a discrete one)."""

    A: Any = None
    """State matrix ``[n_x][n_x]``."""
    B: Any = None
    """Input matrix ``[n_x][n_u]``."""
    C: Any = None
    """Output matrix ``[n_y][n_x]``."""
    D: Any = None
    """Feedthrough ``[n_y][n_u]`` (default: zeros)."""
    dt: float | None = None
    """Sample time of a discrete system ..."""
    sample_time: float | None = None
    """... or the zero-order-hold sample time of a continuous one (give one of the two)."""

    def __post_init__(self):
        missing = [k for k in ("A", "B", "C") if getattr(self, k) is None]
        if missing:
            raise ValidationError(
                f"plant.ss needs A, B and C (D defaults to zeros); {missing} missing"
            )
        _check_sampling("plant.ss", self.dt, self.sample_time)
        for k in ("A", "B", "C", "D"):
            if getattr(self, k) is not None:
                setattr(self, k, check_matrix(f"plant.ss.{k}", getattr(self, k)))
        if not any(_leaves(self.B)) and not any(_leaves(self.D or [])):
            raise ValidationError(
                f"plant.ss.B={self.B!r}: all zeros, the inputs do not move the plant"
            )


def _check_sampling(key: str, dt, sample_time) -> None:
    """Exactly one of ``dt`` (discrete) and ``sample_time`` (continuous), positive."""
    if (dt is None) == (sample_time is None):
        raise ValidationError(
            f"{key}: give dt (a discrete system) or sample_time (a continuous system "
            f"to discretise), exactly one; got dt={dt}, sample_time={sample_time}"
        )
    for k, v in (("dt", dt), ("sample_time", sample_time)):
        if v is not None:
            check_range(f"{key}.{k}", v, low=0.0, low_open=True)


@dataclass
class FamilyConfig:
    """``plant.family``: the plants the controller may really meet (model error), each of
    the training env's plants drawn anew at every reset (``torchrl_pc.plants.PlantFamily``)."""

    gain: Any = None
    """Gain scale range ``[lo, hi]`` (> 0, log-uniform), per input or ``[[lo, hi], ...]``."""
    time: Any = None
    """Time-constant scale range ``[lo, hi]`` (> 0, log-uniform; the dead time unchanged)."""
    delay: Any = None
    """Dead-time offset range in samples ``[lo, hi]`` (integers, uniform), as ``gain``."""

    @property
    def is_set(self) -> bool:
        return any(getattr(self, f.name) is not None for f in fields(self))


@dataclass
class PlantConfig:
    """The ``plant`` section: a catalogue plant, or your own transfer function or state space."""

    name: str = "paper_machine"
    """Catalogue entry (``torchrl_pc.plants.PLANTS``: LTI plants and nonlinear processes
    such as ``cstr``), used when none of ``model``, ``tf`` and ``ss`` is given."""
    model: str | None = None
    """Your own plant by import path, ``package.module:factory``: a callable (given
    ``kwargs``) returning an ``LTIPlant`` or a ``NonlinearPlant``."""
    kwargs: dict[str, Any] = field(default_factory=dict)
    """Arguments of the catalogue factory (or of ``model``), e.g. ``{tau: 75.0, dt: 10.0}``
    for the column."""
    tf: Any = None
    """Your own plant: ``{num, den, dt}`` (discrete) or ``{num, den, sample_time}``
    (a :class:`TransferFunctionConfig`; typed ``Any`` so hydra can set it from the command line)."""
    ss: Any = None
    """... or in state space: ``{A, B, C, D, dt}`` or ``{A, B, C, D, sample_time}``
    (a :class:`StateSpaceConfig`; ``D`` may be left out)."""
    u_bounds: Any = None
    """Input box ``[low, high]`` (per input for MIMO); needed with ``tf`` or ``ss``, else the
    catalogue's."""
    y_bounds: Any = None
    """Output box, as ``u_bounds``."""
    gain_scale: float = 1.0
    """Multiplies the plant's gain (B and D); 2 is the journal's plant change."""
    delay: Any = 0
    """Input dead time in samples (one integer, or one per input), simulated exactly ..."""
    dead_time: float | None = None
    """... or in the plant's time unit, rounded to samples (with a warning if not a multiple)."""
    family: FamilyConfig = field(default_factory=FamilyConfig)
    """Train on a family of plants around this one (model error); unset: the plant alone."""
    u_labels: Any = None
    """Axis labels of the inputs, with units, for figures (``["steam flow [kg/s]"]``; default:
    the catalogue's, or ``u1 [-]`` ...)."""
    y_labels: Any = None
    """Axis labels of the outputs, as ``u_labels``."""

    def __post_init__(self):
        self.tf = _subsection("plant.tf", self.tf, TransferFunctionConfig, "{num, den, dt}")
        self.ss = _subsection("plant.ss", self.ss, StateSpaceConfig, "{A, B, C, D, dt}")
        given = [f"plant.{k}" for k in ("model", "tf", "ss") if getattr(self, k) is not None]
        if given == ["plant.tf", "plant.ss"]:
            raise ValidationError("give plant.tf (a transfer function) or plant.ss, not both")
        if len(given) > 1:
            raise ValidationError(
                f"give one of plant.model, plant.tf and plant.ss, not {' and '.join(given)}"
            )
        if self.model is not None:
            if not isinstance(self.model, str) or self.model.count(":") != 1:
                raise ValidationError(
                    f"plant.model={self.model!r}: give 'package.module:factory', a callable "
                    "that returns an LTIPlant or a NonlinearPlant"
                )
        own = "plant.tf" if self.tf is not None else "plant.ss" if self.ss is not None else None
        if own is None and self.model is None:
            check_choice("plant.name", self.name, tuple(PLANTS))
        elif own is not None and (self.u_bounds is None or self.y_bounds is None):
            raise ValidationError(
                f"a plant given by {own} needs plant.u_bounds and plant.y_bounds "
                "(the boxes the controller and the setpoints live in)"
            )
        for key in ("u_bounds", "y_bounds"):
            if getattr(self, key) is not None:
                check_bounds(f"plant.{key}", getattr(self, key))
        for key in ("u_labels", "y_labels"):
            value = getattr(self, key)
            if isinstance(value, str):
                setattr(self, key, [value])
            elif value is not None and not all(isinstance(x, str) and x for x in value):
                raise ValidationError(
                    f"plant.{key}={value!r}: must be a list of non-empty strings, one per channel"
                )
        check_range("plant.gain_scale", self.gain_scale)
        if self.gain_scale == 0:
            raise ValidationError("plant.gain_scale=0: must be finite and non-zero")
        delays = self.delay if isinstance(self.delay, (list, tuple)) else [self.delay]
        if not delays or any(
            isinstance(d, bool) or not isinstance(d, int) or d < 0 for d in delays
        ):
            raise ValidationError(
                f"plant.delay={self.delay!r}: must be an integer >= 0 (samples) or a list of "
                "them, one per input"
            )
        if self.dead_time is not None:
            check_range("plant.dead_time", self.dead_time, low=0.0)
            if any(delays):
                raise ValidationError(
                    "give plant.delay (samples) or plant.dead_time (time), not both"
                )


@dataclass
class LossConfig:
    """The ``loss`` section: TorchRL's ``DDPGLoss`` and its target networks."""

    gamma: float = 0.9
    """Discount; shorter than the paper's 0.99: the plant settles in about 10 steps."""
    loss_function: str = "l2"
    """Critic regression loss: ``l2``, ``l1`` or ``smooth_l1``."""
    target_update: str = "soft"
    """``soft`` (Polyak, ``tau``) or ``hard`` (copy every ``hard_every`` updates, the paper)."""
    tau: float = 0.002
    """Soft-update rate: slow targets keep a solved policy solved (0.88 -> 0.98, 5 seeds)."""
    hard_every: int = 500
    """Updates between hard target copies."""
    implementation: str = "direct"
    """``direct``: ``DDPGLoss`` calling its networks without parameter swaps and a one-call
    soft update (the same numbers, faster); ``torchrl``: TorchRL's forward and ``SoftUpdate``."""

    def __post_init__(self):
        check_range("loss.gamma", self.gamma, low=0.0, high=1.0, high_open=True)
        check_choice("loss.loss_function", self.loss_function, ("l2", "l1", "smooth_l1"))
        # the rule is validation.check_target_update's (the builder's), written out here
        # because the config reference reads each key's allowed values from these calls
        check_choice("loss.target_update", self.target_update, ("soft", "hard"))
        check_range("loss.tau", self.tau, low=0.0, high=1.0, low_open=True)
        check_int("loss.hard_every", self.hard_every, low=1)
        check_choice("loss.implementation", self.implementation, LOSS_IMPLEMENTATIONS)


@dataclass
class OptimConfig:
    """The ``optim`` section: Adam for the actor and the critic."""

    actor_lr: float = 1e-3
    """Actor learning rate."""
    critic_lr: float = 1e-3
    """Critic learning rate."""
    critic_weight_decay: float = 0.0
    """L2 on the critic (the journal: 1e-4)."""
    grad_clip: float | None = None
    """Clip each network's gradient norm to this (null: no clipping)."""
    lr_after_solve: float = 0.1
    """Scale both learning rates by this once the criterion first holds (keeps it solved)."""

    def __post_init__(self):
        check_range("optim.actor_lr", self.actor_lr, low=0.0, low_open=True)
        check_range("optim.critic_lr", self.critic_lr, low=0.0, low_open=True)
        check_range("optim.critic_weight_decay", self.critic_weight_decay, low=0.0)
        if self.grad_clip is not None:
            check_range("optim.grad_clip", self.grad_clip, low=0.0, low_open=True)
        check_range("optim.lr_after_solve", self.lr_after_solve, low=0.0, high=1.0, low_open=True)


@dataclass
class ReplayConfig:
    """The ``replay`` section: TorchRL's (prioritized) replay buffer."""

    size: int = 100_000
    """Capacity in transitions."""
    prioritized: bool = True
    """Prioritized experience replay (paper); false: uniform."""
    alpha: float = 0.6
    """Priority exponent."""
    beta: float = 0.4
    """Importance-sampling exponent at the start, annealed linearly to ``beta_end`` ..."""
    beta_end: float = 1.0
    """... this ..."""
    beta_anneal_frames: int = 50_000
    """... over this many frames."""
    batch_size: int = 128
    """Transitions per update."""

    def __post_init__(self):
        check_int("replay.size", self.size, low=1)
        check_range("replay.alpha", self.alpha, low=0.0, high=1.0)
        check_range("replay.beta", self.beta, low=0.0, high=1.0)
        check_range("replay.beta_end", self.beta_end, low=0.0, high=1.0)
        check_int("replay.beta_anneal_frames", self.beta_anneal_frames, low=1)
        check_int("replay.batch_size", self.batch_size, low=1)
        if self.size < self.batch_size:
            raise ValidationError(
                f"replay.size={self.size}: must be at least replay.batch_size={self.batch_size}"
            )


@dataclass
class CollectorConfig:
    """The ``collector`` section: how much is collected and how often the agent updates."""

    frames_per_batch: int = 256
    """Transitions per collection (a multiple of ``env.num_envs``): 4 steps of 64 plants."""
    updates_per_batch: int = 32
    """Gradient updates after each collection (update-to-data ratio 1/8)."""
    init_random_frames: int = 1024
    """Random-policy transitions before learning (Algorithm 1, line 2)."""
    total_frames: int = 200_000
    """Training budget in transitions (collected in whole batches: the last one ends at or
    past it)."""
    trim: bool = False
    """Collect with the actor inside the evaluation trim (needs ``eval.trim_gain``)."""

    def __post_init__(self):
        check_int("collector.frames_per_batch", self.frames_per_batch, low=1)
        check_int("collector.updates_per_batch", self.updates_per_batch)
        check_int("collector.init_random_frames", self.init_random_frames)
        check_int("collector.total_frames", self.total_frames, low=1)


@dataclass
class EvalConfig:
    """The ``eval`` section: the solved criterion during training and what is kept."""

    every_frames: int = 1024
    """Evaluate the solved criterion this often (about 50 ms each)."""
    stop_when_solved: bool = True
    """Stop at the first solved evaluation ..."""
    evals_after_solve: int = 0
    """... after this many more evaluations (stability measurement)."""
    max_wall_time_s: float | None = None
    """Stop after this many seconds (null: no limit)."""
    figure_every: int = 10
    """Log a step-response figure every this many evaluations (and at solves)."""
    keep: str = "last_solved"
    """The exported policy: the last solved evaluation's actor, or ``best_solved`` (lowest IAE)."""
    policy: str = "live"
    """Evaluate and export the ``live`` actor or the Polyak-averaged ``target`` one."""
    sigma_after_solve: float | None = None
    """Cap the exploration sigma once solved (null: no cap)."""
    trim_gain: Any = "auto"
    """Judge (and deploy) the actor inside an integrating setpoint trim with this gain per
    sample (null: no trim; ``auto``: off on the paper's plants, ``dt / (2 theta)`` capped at
    0.1 on any other, from its FOPDT fit; on a ``plant.family`` tuned for its worst member,
    the paper's plants included) ..."""
    trim_window: float = 0.1
    """... integrating only while ``|e| <= trim_window`` (without a hold) ..."""
    trim_hold: Any = "auto"
    """... or, with a hold, once the setpoint has been constant this many samples, which
    rejects loads (null: no hold; ``auto``: the plant-scaled criterion's band start, none
    on the paper's plants)."""

    def __post_init__(self):
        check_int("eval.every_frames", self.every_frames, low=1)
        check_int("eval.evals_after_solve", self.evals_after_solve)
        if self.max_wall_time_s is not None:
            check_range("eval.max_wall_time_s", self.max_wall_time_s, low=0.0, low_open=True)
        check_int("eval.figure_every", self.figure_every, low=1)
        check_choice("eval.keep", self.keep, ("last_solved", "best_solved"))
        check_choice("eval.policy", self.policy, ("live", "target"))
        if self.sigma_after_solve is not None:
            check_range("eval.sigma_after_solve", self.sigma_after_solve, low=0.0)
        if self.trim_gain not in (None, "auto"):
            if isinstance(self.trim_gain, bool) or not isinstance(self.trim_gain, (int, float)):
                raise ValidationError(
                    f"eval.trim_gain={self.trim_gain!r}: must be null, auto or a number in (0, 1]"
                )
            check_range("eval.trim_gain", self.trim_gain, low=0.0, high=1.0, low_open=True)
        check_range("eval.trim_window", self.trim_window, low=0.0, low_open=True)
        if self.trim_hold not in (None, "auto"):
            if isinstance(self.trim_hold, bool) or not isinstance(self.trim_hold, int):
                raise ValidationError(
                    f"eval.trim_hold={self.trim_hold!r}: must be null, auto or an integer >= 0"
                )
            check_int("eval.trim_hold", self.trim_hold)


@dataclass
class CheckpointConfig:
    """The ``checkpoint`` section: when ``checkpoint.pt`` is written during training."""

    every_evals: int = 10
    """Write a checkpoint every this many evaluations (0: only at the end) ..."""
    every_s: float = 60.0
    """... or when this many seconds have passed since the last one (0: no time trigger)."""

    def __post_init__(self):
        check_int("checkpoint.every_evals", self.every_evals)
        check_range("checkpoint.every_s", self.every_s, low=0.0)


@dataclass
class ExportConfig:
    """The ``export`` section: what a run writes for deployment besides ``policy.pt2``."""

    onnx: bool = True
    """Also write ``policy.onnx`` and ``controller.onnx`` (the torch-free deployment,
    :class:`torchrl_pc.deploy.Controller`); false: ``policy.pt2`` alone, for runs nobody
    deploys (a sweep's trials, tests), about 2 s less per run."""


@dataclass
class LoggerConfig:
    """The ``logger`` section: a ``torchrl.record.loggers`` backend."""

    backend: str = "wandb"
    """``wandb``, ``csv``, ``tensorboard`` or ``none``."""
    mode: str = "offline"
    """wandb mode: ``offline`` (upload later with ``wandb sync``), ``online`` or ``disabled``."""
    project: str = "torchrl-pc"
    """wandb project."""
    exp_name: str = "ddpg"
    """Experiment name."""
    group: str | None = None
    """wandb group the run belongs to (a sweep sets it to the sweep's name)."""

    def __post_init__(self):
        check_choice("logger.backend", self.backend, ("wandb", "csv", "tensorboard", "none"))
        check_choice("logger.mode", self.mode, ("offline", "online", "disabled"))


@dataclass
class RelearnConfig:
    """The ``relearn`` section: online re-learning from a model identified on the plant.

    With ``model_based: true``, ``init_from`` (the trained run) and ``plant`` (the changed
    plant), the recipe runs :func:`torchrl_pc.training.relearn.relearn`: short probes of
    the policy on one plant, an ARX model fitted to them, training on ``env.num_envs``
    copies of the model, a check on the plant, until the criterion holds there.
    """

    model_based: bool = False
    """Re-learn on an identified model (SISO plants); false: train on the plant itself."""
    probe_frames: int = 32
    """Plant steps per round (one plant, the policy with exploration): the plant time."""
    max_rounds: int = 6
    """Rounds of probe, fit, re-learn, check before giving up."""

    def __post_init__(self):
        check_int("relearn.probe_frames", self.probe_frames, low=1)
        check_int("relearn.max_rounds", self.max_rounds, low=1)


@dataclass
class TrainConfig:
    """A whole training run: the sections above and the run-level keys."""

    seed: int = 0
    """Seeds torch, the env's generator and the replay buffer's."""
    resume: str | None = None
    """A run directory (or its ``checkpoint.pt``) to continue from, bit-exactly."""
    init_from: str | None = None
    """Or a trained run to start from (its networks; fresh replay and optimisers)."""
    run_dir: str | None = None
    """Where a recipe writes the run (default: hydra's ``outputs/<date>/<time>``)."""
    plant: PlantConfig = field(default_factory=PlantConfig)
    env: EnvConfig = field(default_factory=EnvConfig)
    agent: AgentConfig = field(default_factory=AgentConfig)
    loss: LossConfig = field(default_factory=LossConfig)
    optim: OptimConfig = field(default_factory=OptimConfig)
    replay: ReplayConfig = field(default_factory=ReplayConfig)
    collector: CollectorConfig = field(default_factory=CollectorConfig)
    eval: EvalConfig = field(default_factory=EvalConfig)
    checkpoint: CheckpointConfig = field(default_factory=CheckpointConfig)
    export: ExportConfig = field(default_factory=ExportConfig)
    logger: LoggerConfig = field(default_factory=LoggerConfig)
    relearn: RelearnConfig = field(default_factory=RelearnConfig)

    def __post_init__(self):
        check_int("seed", self.seed)
        if self.resume and self.init_from:
            raise ValidationError(
                "give resume (continue a run) or init_from (start from its policy), not both"
            )
        c, e = self.collector, self.env
        check_frames_per_batch(c.frames_per_batch, e.num_envs)
        if self.relearn.model_based and not self.init_from:
            raise ValidationError(
                "relearn.model_based=true needs init_from=<run_dir>: the trained run whose "
                "policy re-learns on the changed plant"
            )
        check_memory_fits(
            self.agent.memory,
            loss_implementation=self.loss.implementation,
            collector_trim=c.trim,
        )
        if c.trim and self.eval.trim_gain is None:
            raise ValidationError("collector.trim needs eval.trim_gain (the trim to collect with)")
        if self.agent.max_move is not None and e.observation == "manual" and e.history_u < 1:
            # with observation=auto the history is known once the plant is: make_agent checks
            raise ValidationError(
                f"agent.max_move={self.agent.max_move} (velocity-form actor) adds its move to "
                "u_(t-1): the env must observe it, set env.history_u >= 1"
            )
        s = self.eval.sigma_after_solve
        if s is not None and s > self.agent.sigma_init:
            raise ValidationError(
                f"eval.sigma_after_solve={s}: a cap must be at most agent.sigma_init="
                f"{self.agent.sigma_init}"
            )

    def to_dict(self) -> dict:
        """Plain containers (for ``summary.json``, checkpoints and loggers)."""
        return OmegaConf.to_container(OmegaConf.structured(self))


def make_config(cfg: TrainConfig | DictConfig | Mapping | None = None) -> TrainConfig:
    """A validated :class:`TrainConfig` from a typed config, a hydra config or a mapping.

    A mapping may give any subset of the keys; the rest take the schema's
    defaults. Unknown keys, values of the wrong type and invalid values raise a
    ``ValueError`` naming the key (``env.num_envs``) and what is allowed.
    """
    if isinstance(cfg, TrainConfig):
        return make_config(cfg.to_dict())  # re-validates a config edited after construction
    if isinstance(cfg, DictConfig):  # plain containers: keys forced in with hydra's `+` too
        cfg = OmegaConf.to_container(cfg, resolve=True)
    try:
        merged = OmegaConf.merge(OmegaConf.structured(TrainConfig), cfg or {})
        return OmegaConf.to_object(merged)
    except ConfigKeyError as err:
        key = err.full_key or err.key
        section = key.rsplit(".", 1)[0] if "." in key else None
        node = TrainConfig if section is None else _section_type(section)
        allowed = sorted(f.name for f in fields(node)) if node else []
        where = section or "the top level"
        raise ValidationError(f"unknown key {key}; allowed in {where}: {allowed}") from None
    except OmegaConfBaseException as err:
        msg = str(err).split("\n")[0]
        raise ValidationError(f"{err.full_key}: {msg}") from None


def _subsection(key: str, value, kind: type, form: str):
    """``value`` (a mapping from the command line or a dict) as the dataclass ``kind``."""
    if value is None or isinstance(value, kind):
        return value
    if not isinstance(value, Mapping):
        raise ValidationError(f"{key}={value!r}: must be a mapping {form}")
    allowed = [f.name for f in fields(kind)]
    unknown = sorted(set(value) - set(allowed))
    if unknown:
        raise ValidationError(f"unknown key {key}.{unknown[0]}; allowed in {key}: {allowed}")
    return kind(**value)


def _leaves(value) -> list:
    """The numbers of a nested list of coefficients."""
    if isinstance(value, (list, tuple)):
        return [x for v in value for x in _leaves(v)]
    return [value]


def _section_type(dotted: str):
    """The dataclass of a dotted section name (``plant.tf`` -> TransferFunctionConfig)."""
    sections = {
        "plant.tf": TransferFunctionConfig,
        "plant.ss": StateSpaceConfig,
        "plant.family": FamilyConfig,
    }
    sections.update({f.name: f.default_factory for f in fields(TrainConfig) if f.name in _SECTIONS})
    return sections.get(dotted)


_SECTIONS = (
    "plant", "env", "agent", "loss", "optim", "replay", "collector", "eval", "checkpoint", "export",
    "logger", "relearn",
)  # fmt: skip


ConfigStore.instance().store(name=SCHEMA_NAME, node=TrainConfig)
