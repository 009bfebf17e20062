"""What a resume may change: the run continues as it was configured, where it now is.

``resume=<run_dir>`` continues the run in ``<run_dir>`` (a copied or moved run resumes
where it now is) with the config saved in its checkpoint. Only the keys of
:data:`RESUMABLE` may change, the ones that say how long or how a run is watched, never
what it learns: the frame and wall-time budgets, when to stop after solving, checkpoint
cadence, what it exports and the logger. Any other change is refused naming the key, the
two values and the ``init_from`` command that starts a new run from this one's networks
instead.

Examples
--------
>>> is_resumable("collector.total_frames"), is_resumable("logger.backend")
(True, True)
>>> is_resumable("optim.actor_lr")
False
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

from omegaconf import OmegaConf

from torchrl_pc.training.checkpoint import load_checkpoint
from torchrl_pc.training.config import TrainConfig, make_config
from torchrl_pc.validation import ValidationError

__all__ = [
    "RESUMABLE",
    "is_resumable",
    "resumable_keys",
    "resume_dir",
    "check_resume_dir",
    "resumed_config",
    "frames_done",
]

#: The keys a resume may change (a trailing dot: the whole section).
RESUMABLE = (
    "collector.total_frames",
    "eval.max_wall_time_s",
    "eval.stop_when_solved",
    "eval.evals_after_solve",
    "checkpoint.",
    "export.",
    "logger.",
)


def is_resumable(key: str) -> bool:
    """Whether ``key`` (dotted) may change on a resume."""
    return any(key.startswith(k) if k.endswith(".") else key == k for k in RESUMABLE)


def resumable_keys() -> str:
    """:data:`RESUMABLE` as a message lists it (``checkpoint.*`` for a section)."""
    return ", ".join(k + "*" if k.endswith(".") else k for k in RESUMABLE)


def resume_dir(source: str | Path) -> Path:
    """The run directory of a ``resume`` path (the directory, or a checkpoint's parent)."""
    path = Path(source)
    return path if path.is_dir() else path.parent


def check_resume_dir(source: str | Path, run_dir: str | Path) -> None:
    """A resume writes into the resumed run's own directory: refuse any other ``run_dir``."""
    here = resume_dir(source)
    if Path(run_dir).resolve() != here.resolve():
        raise ValidationError(
            f"run_dir={run_dir}: a resume continues the run in its own directory, "
            f"resume={source} ({here}); leave run_dir out, or start a new run there from this "
            f"one's networks with init_from={here} run_dir={run_dir}"
        )


def frames_done(source: str | Path) -> int:
    """The frames the checkpoint at ``source`` has collected."""
    return int(load_checkpoint(source, key="resume", mmap=True)["counters"]["frames"])


def resumed_config(source: str | Path, changes: Mapping | TrainConfig | None = None) -> TrainConfig:
    """The config that resumes the run at ``source``: its checkpoint's own, with ``changes``.

    ``changes`` is a nested mapping of the keys given for the resume (or a whole
    :class:`TrainConfig`, every key of which is then compared); keys whose value equals
    the saved one are no change. ``resume`` is ``source`` and ``run_dir`` its directory.

    Raises
    ------
    ValueError
        A change outside :data:`RESUMABLE` (naming every such key), a ``run_dir`` other
        than the resumed run's directory, or no readable checkpoint at ``source``.
    """
    state = load_checkpoint(source, key="resume", mmap=True)  # config and histories only
    saved = make_config(_pinned(state)).to_dict()
    here = resume_dir(source)
    given = changes.to_dict() if isinstance(changes, TrainConfig) else dict(changes or {})
    asked_dir = given.pop("run_dir", None)
    given.pop("resume", None)
    if asked_dir:
        check_resume_dir(source, asked_dir)
    _drop_auto_observation(given, saved)
    merged = OmegaConf.to_container(OmegaConf.merge(OmegaConf.create(saved), given))
    merged.update(resume=str(source), run_dir=str(here))
    cfg = make_config(merged)
    refused = [
        (k, old, new)
        for k, (old, new) in _changes(saved, cfg.to_dict()).items()
        if k not in ("resume", "run_dir") and not is_resumable(k)
    ]
    if refused:
        what = ", ".join(f"{k}={new!r} (the run's: {old!r})" for k, old, new in refused)
        keys = " ".join(f"{k}={new}" for k, _, new in refused)
        raise ValidationError(
            f"resume={source}: {what} cannot change on a resume, which continues the run as "
            f"it was trained; a resume may change {resumable_keys()}. To train a new run from this "
            f"one's networks with the change: init_from={here} {keys}"
        )
    return cfg


def _pinned(state: dict) -> dict:
    """The checkpoint's config, its observation pinned to the histories its env holds (a
    checkpoint from before configs recorded them said ``auto``) and its reward to the
    output's units where it was written before ``env.reward_units`` (eq (1) was then in
    them)."""
    cfg = dict(state["config"])
    env = dict(cfg.get("env") or {})
    if "reward_units" not in env:
        env["reward_units"] = "output"
        cfg["env"] = env
    tensors = state.get("env") or {}
    if env.get("observation", "auto") == "auto" and "y_hist" in tensors and "u_hist" in tensors:
        env.update(
            observation="manual",
            history_y=int(tensors["y_hist"].shape[1]),
            history_u=int(tensors["u_hist"].shape[1]),
        )
        cfg["env"] = env
    return cfg


def _drop_auto_observation(given: dict, saved: dict) -> None:
    """``env.observation=auto`` given for a run whose config pinned what ``auto`` built is no
    change, unless it asks for longer histories than the pinned ones (``auto`` keeps the
    larger): drop those keys from ``given``."""
    env, pinned = given.get("env"), saved["env"]
    if not isinstance(env, Mapping) or env.get("observation", "auto") != "auto":
        return
    if all(env.get(k, 0) <= pinned[k] for k in ("history_y", "history_u")):
        given["env"] = {
            k: v for k, v in env.items() if k not in ("observation", "history_y", "history_u")
        }


def _changes(old: Mapping, new: Mapping, prefix: str = "") -> dict[str, tuple]:
    """Dotted keys whose values differ between two nested configs: ``{key: (old, new)}``."""
    out = {}
    for k in sorted(set(old) | set(new)):
        a, b = old.get(k), new.get(k)
        if isinstance(a, Mapping) and isinstance(b, Mapping) and a and b:
            out.update(_changes(a, b, f"{prefix}{k}."))
        elif a != b:
            out[f"{prefix}{k}"] = (a, b)
    return out
