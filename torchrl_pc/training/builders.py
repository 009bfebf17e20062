"""Building blocks of a training run, each from one section of the typed config.

``make_plant_from_config`` (``plant``), ``make_environment`` (``env``),
``make_collector``, ``make_replay_buffer`` (``replay``), ``make_optimizers``
(``optim``); the agent and loss builders live in :mod:`torchrl_pc.agents.ddpg`.
The sections are the dataclasses of :mod:`torchrl_pc.training.config`, already
validated; the builders add only the checks that need the plant.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import warnings
from collections.abc import Mapping

import control
import torch
from torchrl.collectors import Collector
from torchrl.data import (
    LazyTensorStorage,
    TensorDictPrioritizedReplayBuffer,
    TensorDictReplayBuffer,
)

from torchrl_pc.envs.process_control import ProcessControlEnv, state_history
from torchrl_pc.envs.setpoints import SetpointError
from torchrl_pc.plants.registry import build_plant
from torchrl_pc.plants.family import PlantFamily
from torchrl_pc.plants.lti import LTIPlant
from torchrl_pc.plants.nonlinear import NonlinearPlant
from torchrl_pc.training.config import EnvConfig, PlantConfig, ReplayConfig, make_config
from torchrl_pc.validation import ValidationError, check_frames_per_batch

__all__ = [
    "make_plant_from_config",
    "make_family_from_config",
    "make_environment",
    "make_collector",
    "make_replay_buffer",
    "make_optimizers",
]


def make_plant_from_config(cfg: PlantConfig | Mapping) -> LTIPlant:
    """The ``plant`` section: a catalogue ``name`` (with ``kwargs``), a transfer function or
    a state-space model.

    ``tf: {num, den, dt}`` gives a discrete transfer function (``dt`` its sample
    time), ``tf: {num, den, sample_time}`` a continuous one discretised by
    zero-order hold at ``sample_time``; ``ss: {A, B, C, D, dt}`` and ``ss: {A, B, C, D,
    sample_time}`` the same in state space (``D`` zeros when left out). ``u_bounds`` /
    ``y_bounds`` override or supply the bounds. MIMO: ``num``/``den`` as nested lists
    ``[n_y][n_u][coeffs]``. ``gain_scale`` multiplies the plant's gain (its ``B`` and
    ``D``): the journal's plant change for online re-learning is ``gain_scale=2``.
    ``u_labels`` / ``y_labels`` name the channels in figures. A plant with a zero
    steady-state gain in some loop is refused.

    Examples
    --------
    >>> p = make_plant_from_config({"name": "paper_machine", "gain_scale": 2.0})
    >>> round(float(p.dc_gain[0, 0]), 3)
    0.25
    """
    if not isinstance(cfg, PlantConfig):
        cfg = make_config({"plant": dict(cfg)}).plant
    plant = _plant_from_config(cfg)
    if isinstance(plant, NonlinearPlant):
        _refuse_lti_edits(plant, cfg)
    labels = {k: getattr(cfg, k) for k in ("u_labels", "y_labels") if getattr(cfg, k)}
    if labels:
        try:
            plant = plant.replace(**labels)
        except ValueError as err:
            raise ValidationError(f"plant.{err}") from None
    if cfg.gain_scale != 1.0:
        s = cfg.gain_scale
        plant = plant.replace(B=plant.B * s, D=plant.D * s, name=f"{plant.name} (gain x{s:g})")
    source = next(f"plant.{k}" for k in ("tf", "ss", "model", "name") if getattr(cfg, k))
    _check_gain(plant, source)
    delay = _delay_samples(cfg, plant)
    if any(delay) and isinstance(plant, NonlinearPlant):  # the inputs enter late
        plant = plant.replace(input_delay=delay)
    elif any(delay):
        plant = plant.with_input_delay(delay)
    return plant


def _refuse_lti_edits(plant: NonlinearPlant, cfg: PlantConfig) -> None:
    """``plant.gain_scale`` (it scales an LTI model's matrices), refused on a nonlinear plant."""
    if cfg.gain_scale != 1.0:
        raise ValidationError(
            f"plant.gain_scale: not supported for the nonlinear plant {plant.name!r} (it "
            "scales an LTI model's B and D); write the gain into the model's balances "
            "(plant.model, plant.kwargs), or draw the actuator's gain with plant.family.gain"
        )


def _check_gain(plant: LTIPlant, key: str) -> None:
    """Refuse a plant with an output no input moves at steady state (in slope, for an
    integrating one), or an input that moves no output: a setpoint tracker has nothing to
    learn in that loop. An integrating plant needs one output: the baselines and the
    criterion pair its input and output as one level loop."""
    if plant.integrating and plant.n_y > 1:
        raise ValidationError(
            f"plant {plant.name!r} ({key}): it has a pole at z = 1 (an integrator) and "
            f"{plant.n_y} outputs; integrating plants are supported with one output (a level "
            "loop); close the level loops of a MIMO plant first and give the rest as a stable "
            "plant"
        )
    try:
        g = plant.loop_gain
    except ValueError as err:
        raise ValidationError(f"{key}: {err}") from None
    scale = float(g.abs().max())
    dead_y = [i for i in range(plant.n_y) if float(g[i].abs().max()) <= 1e-9 * max(scale, 1.0)]
    dead_u = [j for j in range(plant.n_u) if float(g[:, j].abs().max()) <= 1e-9 * max(scale, 1.0)]
    if dead_y or dead_u:
        what = f"outputs {dead_y}" if dead_y else f"inputs {dead_u}"
        raise ValidationError(
            f"plant {plant.name!r} ({key}): its "
            f"{'integrating' if plant.integrating else 'steady-state'} gain is zero for {what} "
            f"({plant.gain_text()}): no constant input holds a setpoint there; a setpoint "
            "tracker needs a non-zero gain in every loop"
        )


def make_family_from_config(plant: LTIPlant, cfg: PlantConfig | Mapping) -> PlantFamily | None:
    """``plant.family`` around ``plant`` (the built nominal plant), or None when unset.

    Examples
    --------
    >>> from torchrl_pc.plants import fopdt
    >>> fam = make_family_from_config(fopdt(), {"name": "fopdt", "family": {"gain": [0.7, 1.4]}})
    >>> fam.gain, fam.max_delay
    ([(0.7, 1.4)], [3])
    """
    if not isinstance(cfg, PlantConfig):
        cfg = make_config({"plant": dict(cfg)}).plant
    f = cfg.family
    if not f.is_set:
        return None
    return PlantFamily(plant, gain=f.gain, time=f.time, delay=f.delay, where="plant.family")


def _delay_samples(cfg: PlantConfig, plant: LTIPlant) -> list[int]:
    """``plant.delay`` per input, or ``plant.dead_time`` rounded to samples."""
    if cfg.dead_time is None:
        d = cfg.delay if isinstance(cfg.delay, (list, tuple)) else [cfg.delay] * plant.n_u
        if len(d) != plant.n_u:
            raise ValidationError(
                f"plant.delay={cfg.delay!r}: one delay per input, the plant has {plant.n_u}"
            )
        return list(d)
    samples = cfg.dead_time / plant.dt
    d = int(math.floor(samples + 0.5))
    if abs(samples - d) > 1e-9:
        warnings.warn(
            f"plant.dead_time={cfg.dead_time} is not a multiple of the sample time {plant.dt}: "
            f"rounded to {d} samples ({d * plant.dt} {plant.time_unit})",
            stacklevel=2,
        )
    return [d] * plant.n_u


def _plant_from_config(cfg: PlantConfig) -> LTIPlant:
    ub, yb, tf, ss = cfg.u_bounds, cfg.y_bounds, cfg.tf, cfg.ss
    if ss is not None:
        with _named("plant.ss", _given(ss)):
            D = ss.D if ss.D is not None else [[0.0] * len(ss.B[0]) for _ in ss.C]
            if ss.dt is not None:
                plant = LTIPlant(ss.A, ss.B, ss.C, D, dt=float(ss.dt), name="custom")
            else:
                sys = control.ss(ss.A, ss.B, ss.C, D)
                plant = LTIPlant.from_control(sys, dt=float(ss.sample_time), name="custom")
    elif tf is not None:
        with _named("plant.tf", _given(tf)):
            if tf.dt is not None:
                sys = control.tf(tf.num, tf.den, dt=float(tf.dt))
                plant = LTIPlant.from_control(sys, name="custom")
            else:
                sys = control.tf(tf.num, tf.den)
                plant = LTIPlant.from_control(sys, dt=float(tf.sample_time), name="custom")
    elif cfg.model is not None:
        with _named("plant.model", cfg.model):
            plant = build_plant(cfg.model, cfg.kwargs)
    else:
        with _named("plant.kwargs", cfg.kwargs):
            plant = build_plant(cfg.name, cfg.kwargs, key="plant.name")
    for key, value in (("u_bounds", ub), ("y_bounds", yb)):
        if value is not None:
            with _named(f"plant.{key}", value):
                plant = plant.replace(**{key: value})
    return plant


def _given(section) -> dict:
    """The fields of a config section that were set (for an error message)."""
    return {f.name: v for f in dataclasses.fields(section) if (v := getattr(section, f.name))
            is not None}  # fmt: skip


@contextlib.contextmanager
def _named(key: str, value):
    """Re-raise a ``ValueError`` or ``TypeError`` from building ``key`` as a ``ValueError``
    that names it and its value."""
    try:
        yield
    except (ValueError, TypeError) as err:
        msg = " ".join(str(err).split())
        raise ValidationError(f"{key}={value!r}: {msg}") from None


def make_environment(
    plant: LTIPlant,
    cfg: EnvConfig,
    *,
    num_envs: int | None = None,
    seed: int | None = None,
    family: PlantFamily | None = None,
    discount: float = 1.0,
) -> ProcessControlEnv:
    """The ``env`` section: a batched :class:`ProcessControlEnv` for training.

    ``num_envs`` overrides the section's number of plants (the random prefill uses its own);
    ``discount`` is the learner's (``loss.gamma``), which discounts the interlock's penalty
    (``trip_discount``).
    With ``observation: auto`` the output and input histories are at least twice what the
    plant's order needs for a state, plus its dead time (:func:`~torchrl_pc.envs.state_history`;
    with a ``family``, the largest dead time it draws).
    """
    n = cfg.num_envs if num_envs is None else int(num_envs)
    kwargs = cfg.env_kwargs()
    if cfg.observation == "auto":
        h_y, h_u = state_history(plant)
        if family is not None:
            h_u += max(family.max_delay) - max(plant.input_delay)
        kwargs["history_y"] = max(kwargs["history_y"], h_y)
        kwargs["history_u"] = max(kwargs["history_u"], h_u)
    try:
        return ProcessControlEnv(
            plant, batch_size=[n], seed=seed, family=family, trip_discount=discount, **kwargs
        )
    except SetpointError as err:
        raise ValidationError(
            f"env.setpoints={cfg.setpoints!r}: {err.reason} (give setpoint values inside "
            f"plant.y_bounds that the bounded inputs hold, or range / reachable)"
        ) from None


def make_collector(env: ProcessControlEnv, policy, *, frames_per_batch: int) -> Collector:
    """A single-process TorchRL ``Collector`` stepping the batched env without end.

    ``frames_per_batch`` must be a multiple of the number of plants; the
    training loop decides when to stop.
    """
    check_frames_per_batch(frames_per_batch, env.n_envs)
    return Collector(
        env,
        policy,
        frames_per_batch=frames_per_batch,
        total_frames=-1,
        device="cpu",
        storing_device="cpu",
    )


def make_replay_buffer(cfg: ReplayConfig, *, seed: int):
    """``TensorDictPrioritizedReplayBuffer`` (or a uniform one) over a ``LazyTensorStorage``,
    as the ``replay`` section configures it (checked when the section is made).

    Sampling draws from the buffer's own ``torch.Generator`` seeded with ``seed``:
    without one, TorchRL's prioritized sampler falls back to
    NumPy's global generator on the CPU and runs are not reproducible.

    Examples
    --------
    >>> rb = make_replay_buffer(ReplayConfig(size=1000, batch_size=64), seed=0)
    >>> type(rb).__name__
    'TensorDictPrioritizedReplayBuffer'
    """
    storage = LazyTensorStorage(int(cfg.size))
    gen = torch.Generator().manual_seed(int(seed))
    batch_size = cfg.batch_size
    if cfg.prioritized:
        return TensorDictPrioritizedReplayBuffer(
            alpha=cfg.alpha,
            beta=cfg.beta,
            storage=storage,
            batch_size=batch_size,
            priority_key="td_error",
            generator=gen,
        )
    return TensorDictReplayBuffer(storage=storage, batch_size=batch_size, generator=gen)


def make_optimizers(loss, *, actor_lr: float, critic_lr: float, critic_weight_decay: float):
    """Adam for the actor and the critic (L2 on the critic as in the journal)."""
    actor_params = list(loss.actor_network_params.flatten_keys().values(True, True))
    critic_params = list(loss.value_network_params.flatten_keys().values(True, True))
    actor_params = [p for p in actor_params if isinstance(p, torch.nn.Parameter)]
    critic_params = [p for p in critic_params if isinstance(p, torch.nn.Parameter)]
    return (
        torch.optim.Adam(actor_params, lr=actor_lr, foreach=True),
        torch.optim.Adam(
            critic_params, lr=critic_lr, weight_decay=critic_weight_decay, foreach=True
        ),
    )
