"""Building blocks of a training run, each from one section of the config.

``make_plant_from_config``, ``make_environment``, ``make_collector``,
``make_replay_buffer``, ``make_optimizers`` (the agent and loss builders live in
:mod:`torchrl_pc.agents.ddpg`). The config is an OmegaConf/hydra ``DictConfig``
or a plain mapping with the sections of ``recipes/config/ddpg_siso.yaml``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import control
import torch
from torchrl.collectors import Collector
from torchrl.data import (
    LazyTensorStorage,
    TensorDictPrioritizedReplayBuffer,
    TensorDictReplayBuffer,
)

from torchrl_pc.agents.ddpg import AgentConfig
from torchrl_pc.envs.process_control import ProcessControlEnv
from torchrl_pc.plants.catalogue import make_plant
from torchrl_pc.plants.lti import LTIPlant

__all__ = [
    "make_plant_from_config",
    "make_environment",
    "make_collector",
    "make_replay_buffer",
    "make_optimizers",
    "agent_config",
    "to_plain",
]


def to_plain(cfg):
    """An OmegaConf node (or anything) as plain Python containers."""
    try:
        from omegaconf import DictConfig, ListConfig, OmegaConf

        if isinstance(cfg, (DictConfig, ListConfig)):
            return OmegaConf.to_container(cfg, resolve=True)
    except ImportError:  # pragma: no cover
        pass
    return cfg


def make_plant_from_config(cfg: Mapping) -> LTIPlant:
    """The ``plant`` section: a catalogue ``name`` (with ``kwargs``), or a transfer function.

    ``tf: {num, den, dt}`` gives a discrete transfer function (``dt`` its sample
    time), ``tf: {num, den, sample_time}`` a continuous one discretised by
    zero-order hold at ``sample_time``. ``u_bounds`` / ``y_bounds`` override or
    supply the bounds. MIMO: ``num``/``den`` as nested lists ``[n_y][n_u][coeffs]``.
    ``gain_scale`` (default 1) multiplies the plant's gain (its ``B`` and ``D``): the
    journal's plant change for online re-learning is ``gain_scale=2``.
    """
    cfg = to_plain(cfg)
    scale = cfg.get("gain_scale", 1.0)
    scale = 1.0 if scale is None else float(scale)
    if not math.isfinite(scale) or scale == 0.0:
        raise ValueError(f"plant.gain_scale must be finite and non-zero, got {scale}")
    plant = _plant_from_config(cfg)
    if scale == 1.0:
        return plant
    return LTIPlant(
        plant.A,
        plant.B * scale,
        plant.C,
        plant.D * scale,
        dt=plant.dt,
        u_bounds=(plant.u_bounds.low.tolist(), plant.u_bounds.high.tolist()),
        y_bounds=(plant.y_bounds.low.tolist(), plant.y_bounds.high.tolist()),
        name=f"{plant.name} (gain x{scale:g})",
        time_unit=plant.time_unit,
    )


def _plant_from_config(cfg: dict) -> LTIPlant:
    ub, yb = cfg.get("u_bounds"), cfg.get("y_bounds")
    tf = cfg.get("tf")
    if tf:
        num, den = tf["num"], tf["den"]
        if tf.get("dt") is not None and tf.get("sample_time") is not None:
            raise ValueError(
                "give plant.tf.dt (discrete system) or plant.tf.sample_time "
                "(continuous system to discretise), not both"
            )
        if tf.get("dt") is not None:
            sys = control.tf(num, den, dt=float(tf["dt"]))
            plant = LTIPlant.from_control(sys, u_bounds=ub, y_bounds=yb, name="custom")
        else:
            if tf.get("sample_time") is None:
                raise ValueError("a continuous plant.tf needs plant.tf.sample_time")
            sys = control.tf(num, den)
            plant = LTIPlant.from_control(
                sys, dt=float(tf["sample_time"]), u_bounds=ub, y_bounds=yb, name="custom"
            )
        if plant.u_bounds is None or plant.y_bounds is None:
            raise ValueError(
                "a plant given by its transfer function needs plant.u_bounds and plant.y_bounds"
            )
        return plant
    plant = make_plant(cfg.get("name", "paper_machine"), **(cfg.get("kwargs") or {}))
    if ub is not None or yb is not None:
        plant = LTIPlant(
            plant.A,
            plant.B,
            plant.C,
            plant.D,
            dt=plant.dt,
            u_bounds=ub or (plant.u_bounds.low.tolist(), plant.u_bounds.high.tolist()),
            y_bounds=yb or (plant.y_bounds.low.tolist(), plant.y_bounds.high.tolist()),
            name=plant.name,
            time_unit=plant.time_unit,
        )
    return plant


def make_environment(
    plant: LTIPlant, cfg: Mapping, *, num_envs: int | None = None, seed: int | None = None
) -> ProcessControlEnv:
    """The ``env`` section: a batched :class:`ProcessControlEnv` for training."""
    cfg = dict(to_plain(cfg))
    n = int(num_envs if num_envs is not None else cfg.pop("num_envs", 1))
    cfg.pop("num_envs", None)
    return ProcessControlEnv(plant, batch_size=[n], seed=seed, **cfg)


def agent_config(cfg: Mapping) -> AgentConfig:
    """The ``agent`` section as an :class:`AgentConfig` (unknown keys are an error)."""
    cfg = to_plain(cfg)
    fields = AgentConfig.__dataclass_fields__
    unknown = set(cfg) - set(fields)
    if unknown:
        raise ValueError(f"unknown agent settings {sorted(unknown)}; allowed: {sorted(fields)}")
    return AgentConfig(**cfg)


def make_collector(env: ProcessControlEnv, policy, *, frames_per_batch: int) -> Collector:
    """A single-process TorchRL ``Collector`` stepping the batched env without end.

    ``frames_per_batch`` must be a multiple of the number of plants; the
    training loop decides when to stop.
    """
    if frames_per_batch % env.n_envs:
        raise ValueError(
            f"frames_per_batch ({frames_per_batch}) must be a multiple of the "
            f"number of plants ({env.n_envs})"
        )
    return Collector(
        env,
        policy,
        frames_per_batch=frames_per_batch,
        total_frames=-1,
        device="cpu",
        storing_device="cpu",
    )


def make_replay_buffer(
    *,
    size: int,
    batch_size: int,
    prioritized: bool = True,
    alpha: float = 0.6,
    beta: float = 0.4,
    seed: int = 0,
):
    """``TensorDictPrioritizedReplayBuffer`` (or a uniform one) over a ``LazyTensorStorage``.

    Sampling draws from the buffer's own ``torch.Generator`` seeded with ``seed``
    (``buffer._rng``): without one, TorchRL's prioritized sampler falls back to
    NumPy's global generator on the CPU and runs are not reproducible.
    """
    if size < batch_size:
        raise ValueError(f"replay size ({size}) must be at least the batch size ({batch_size})")
    storage = LazyTensorStorage(int(size))
    gen = torch.Generator().manual_seed(int(seed))
    if prioritized:
        if not (0 <= alpha <= 1 and 0 <= beta <= 1):
            raise ValueError(f"need alpha and beta in [0, 1], got alpha={alpha} beta={beta}")
        return TensorDictPrioritizedReplayBuffer(
            alpha=alpha,
            beta=beta,
            storage=storage,
            batch_size=batch_size,
            priority_key="td_error",
            generator=gen,
        )
    return TensorDictReplayBuffer(storage=storage, batch_size=batch_size, generator=gen)


def make_optimizers(loss, *, actor_lr: float, critic_lr: float, critic_weight_decay: float = 0.0):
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
