"""Sweeps on Ray Tune: grid or random search, repeated over seeds, over any recipe key.

A sweep is a set of *trials*, each one training run of a recipe config (``ddpg_siso``
or ``ddpg_mimo``, with its presets and plant configs) plus overrides, in this order:
the sweep's fixed ``overrides``; one *arm*, that is a named variant's overrides
(``variants``) and / or one point of the search space (``params``); and a seed.
Every trial's config is composed and validated before Ray starts, so a misspelt key
or a bad value fails at once, naming it. Random points are drawn here, from
``search_seed``: the same sweep config gives the same trials.

Ray runs the trials, locally with one trial per ``cpus_per_trial`` cores and torch
held to ``torch_threads`` threads (on 2 cores: two trials of one thread each, no
oversubscription), or unchanged on an existing cluster (``address``; every node
needs the project installed). Each trial reports its evaluation metrics to Tune
after every evaluation, so ``scheduler=asha`` can stop bad trials early on
``metric`` against ``frames``, and its summary at the end.

Files in ``out_dir``:

- ``results.csv``: one row per trial (arm, seed, the swept values, solved, time and
  frames to solved, final and kept-policy IAE, stability, budget used, early stop,
  error);
- ``curves.csv``: every evaluation every trial reported (learning curves), gathered
  by Tune, so it is complete on a cluster too;
- ``best_config.yaml``: the best arm (most seeds solved, then the median final
  ``metric``), its overrides and its composed config;
- ``trials/<trial>/``: each run's own directory (on the node that ran it), logged
  to wandb (offline by default) in the group named after the sweep;
- ``ray/``: Tune's experiment state.

Examples
--------
>>> cfg = make_sweep_config({"params": {"agent.exploration": ["ou", "gaussian"]},
...                          "seeds": [0, 1, 2]})
>>> [(a.name, a.overrides) for a in make_arms(cfg)]
[('agent.exploration=ou', ['agent.exploration=ou']), \
('agent.exploration=gaussian', ['agent.exploration=gaussian'])]
>>> make_sweep_config({"search": "grid", "params": {"loss.tau": {"low": 0.001, "high": 0.01}}})
... # doctest: +ELLIPSIS
Traceback (most recent call last):
...
torchrl_pc.validation.ValidationError: sweep.params.loss.tau: a grid needs a list of values, got...
"""

from __future__ import annotations

import csv
import itertools
import math
import os
import random
import re
import statistics
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from hydra.core.config_store import ConfigStore
from omegaconf import DictConfig, OmegaConf

from torchrl_pc.training.config import make_config
from torchrl_pc.validation import check_choice, check_int
from torchrl_pc.validation import ValidationError

__all__ = [
    "SweepConfig",
    "Arm",
    "make_sweep_config",
    "make_arms",
    "make_trials",
    "run_sweep",
    "RESULT_COLUMNS",
    "SWEEP_SCHEMA_NAME",
]

#: The sweep schema's name in hydra's ConfigStore (``torchrl_pc/recipes/config/sweep.yaml``).
SWEEP_SCHEMA_NAME = "sweep_schema"

#: The recipes a sweep can run (config names in :data:`torchrl_pc.recipes.CONFIG_DIR`).
RECIPES = ("ddpg_siso", "ddpg_mimo")

#: The columns of ``results.csv`` after ``trial``, ``arm``, ``seed`` and the swept keys.
RESULT_COLUMNS = (
    "solved",
    "time_to_solved_s",
    "frames_to_solved",
    "final_iae",
    "final_settled_fraction",
    "policy_iae",
    "stability",
    "total_frames",
    "total_wall_time_s",
    "stopped_early",
    "error",
    "overrides",
    "run_dir",
)


@dataclass
class SweepConfig:
    """The ``sweep`` section of ``torchrl_pc/recipes/config/sweep.yaml`` (``torchrl-pc sweep``)."""

    recipe: str = "ddpg_siso"
    """The recipe config every trial starts from: ``ddpg_siso`` or ``ddpg_mimo``."""
    name: str | None = None
    """The sweep's name (wandb group, directory); default ``sweep-<date>-<time>``."""
    out_dir: str | None = None
    """Where the sweep writes; default ``sweeps/<name>``."""
    search: str = "grid"
    """``grid`` (every combination of ``params``) or ``random`` (``num_samples`` draws)."""
    params: Any = None
    """Recipe key -> list of values (grid, or a uniform choice for random search), or
    ``{low, high, log: false, integer: false}`` (random search only)."""
    variants: Any = None
    """Name -> list of overrides: named arms (an ablation: one change each); crossed
    with ``params`` when both are given."""
    num_samples: int = 8
    """Random search: points drawn."""
    search_seed: int = 0
    """Random search: the seed of the draws (the trials' own seeds are ``seeds``)."""
    seeds: list[int] = field(default_factory=lambda: [0, 1])
    """Every arm runs once per seed."""
    overrides: list[str] = field(default_factory=list)
    """Recipe overrides for every trial (a budget, ``preset=...``, ``plant=...``)."""
    address: str | None = None
    """An existing Ray cluster (``ray://host:10001``, ``host:6379`` or ``auto``); none: start
    a Ray instance of this sweep's own here, whatever other Ray runs on the machine or
    ``RAY_ADDRESS`` names."""
    cpus_per_trial: int = 1
    """CPUs Ray gives each trial (trials at once = cores / this)."""
    torch_threads: int = 1
    """torch threads inside a trial."""
    max_concurrent: int | None = None
    """At most this many trials at once (none: as many as the CPUs allow)."""
    scheduler: str = "none"
    """``none`` (every trial runs its budget) or ``asha`` (stop bad trials early)."""
    metric: str = "eval_mean_iae"
    """What ranks arms and what ASHA compares: a reported metric (``eval_<key>`` of the
    criterion's summary, e.g. ``eval_mean_iae``, ``eval_settled_fraction``)."""
    mode: str = "min"
    """``min`` or ``max`` of ``metric``."""
    grace_frames: int = 8192
    """ASHA: frames every trial gets before it can be stopped."""
    reduction_factor: int = 3
    """ASHA: the fraction 1/this of trials promoted at each rung."""
    verbose: int = 1
    """Tune's console output: 0 silent, 1 status, 2 every result."""

    def __post_init__(self):
        self.params = _mapping("sweep.params", self.params)
        self.variants = _mapping("sweep.variants", self.variants)
        check_choice("sweep.recipe", self.recipe, RECIPES)
        check_choice("sweep.search", self.search, ("grid", "random"))
        check_choice("sweep.scheduler", self.scheduler, ("none", "asha"))
        check_choice("sweep.mode", self.mode, ("min", "max"))
        for key, value in (
            ("sweep.num_samples", self.num_samples),
            ("sweep.cpus_per_trial", self.cpus_per_trial),
            ("sweep.torch_threads", self.torch_threads),
            ("sweep.grace_frames", self.grace_frames),
            ("sweep.reduction_factor", self.reduction_factor),
        ):
            check_int(key, value, low=1)
        if self.max_concurrent is not None:
            check_int("sweep.max_concurrent", self.max_concurrent, low=1)
        if not self.seeds:
            raise ValidationError("sweep.seeds: give at least one seed")
        for s in self.seeds:
            check_int("sweep.seeds", s)
        if not self.metric.startswith("eval_"):
            raise ValidationError(
                f"sweep.metric={self.metric!r}: must be a reported evaluation metric, "
                "eval_<key> (eval_mean_iae, eval_settled_fraction, ...)"
            )
        for key, spec in self.params.items():
            _check_spec(key, spec, self.search)
        for name, ov in self.variants.items():
            if not isinstance(ov, (list, tuple)) or not all(isinstance(o, str) for o in ov):
                raise ValidationError(
                    f"sweep.variants.{name}: a list of overrides ('key=value' strings), got {ov!r}"
                )


def _mapping(key: str, value) -> dict:
    if value is None:
        return {}
    if isinstance(value, DictConfig):
        value = OmegaConf.to_container(value, resolve=True)
    if not isinstance(value, Mapping):
        raise ValidationError(f"{key}: a mapping of recipe key -> values, got {value!r}")
    return dict(value)


def _check_spec(key: str, spec, search: str) -> None:
    where = f"sweep.params.{key}"
    if isinstance(spec, (list, tuple)):
        if not spec:
            raise ValidationError(f"{where}: an empty list of values")
        return
    if isinstance(spec, Mapping):
        if search == "grid":
            raise ValidationError(f"{where}: a grid needs a list of values, got {dict(spec)}")
        unknown = set(spec) - {"low", "high", "log", "integer"}
        if unknown or not {"low", "high"} <= set(spec):
            raise ValidationError(
                f"{where}: a range is {{low, high, log, integer}}, got {dict(spec)}"
            )
        low, high = spec["low"], spec["high"]
        if not (isinstance(low, (int, float)) and isinstance(high, (int, float)) and low < high):
            raise ValidationError(f"{where}: needs numbers low < high, got low={low}, high={high}")
        if spec.get("log") and low <= 0:
            raise ValidationError(f"{where}: a log range needs low > 0, got low={low}")
        return
    raise ValidationError(f"{where}: a list of values or a {{low, high}} range, got {spec!r}")


def make_sweep_config(cfg: SweepConfig | DictConfig | Mapping | None = None) -> SweepConfig:
    """A validated :class:`SweepConfig` from a hydra config (its ``sweep`` section, or
    the section itself), a mapping or a :class:`SweepConfig`."""
    if isinstance(cfg, SweepConfig):
        cfg = OmegaConf.to_container(OmegaConf.structured(cfg))
    if isinstance(cfg, DictConfig):
        cfg = OmegaConf.to_container(cfg, resolve=True)
    cfg = dict(cfg or {})
    if set(cfg) == {"sweep"}:
        cfg = dict(cfg["sweep"] or {})
    allowed = set(SweepConfig.__dataclass_fields__)
    unknown = sorted(set(cfg) - allowed)
    if unknown:
        raise ValidationError(
            f"unknown key sweep.{unknown[0]}; allowed in sweep: {sorted(allowed)}"
        )
    return SweepConfig(**cfg)


@dataclass(frozen=True)
class Arm:
    """One configuration a sweep repeats over its seeds."""

    name: str
    overrides: list
    values: dict
    """The swept keys' values at this arm (``params`` only)."""


def make_arms(cfg: SweepConfig) -> list[Arm]:
    """The sweep's arms: variants (or the recipe as it is) x points of ``params``."""
    variants = dict(cfg.variants) or {"": []}
    if not cfg.params:
        points = [{}]
    elif cfg.search == "grid":
        keys, grid = list(cfg.params), itertools.product(*cfg.params.values())
        points = [dict(zip(keys, vs, strict=True)) for vs in grid]
    else:
        rng = random.Random(cfg.search_seed)
        points = [
            {k: _draw(rng, spec) for k, spec in cfg.params.items()} for _ in range(cfg.num_samples)
        ]
    arms = []
    for vname, vov in variants.items():
        for point in points:
            over = [_override(k, v) for k, v in point.items()]
            name = " ".join(x for x in (vname, ",".join(over)) if x) or "defaults"
            arms.append(Arm(name=name, overrides=[*vov, *over], values=point))
    return arms


def _draw(rng: random.Random, spec):
    if isinstance(spec, (list, tuple)):
        return spec[rng.randrange(len(spec))]
    low, high = spec["low"], spec["high"]
    if spec.get("log"):
        x = math.exp(rng.uniform(math.log(low), math.log(high)))
    else:
        x = rng.uniform(low, high)
    return int(round(x)) if spec.get("integer") else float(f"{x:.6g}")


def _override(key: str, value) -> str:
    return f"{key}={_hydra_value(value)}"


def _hydra_value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if value is None:
        return "null"
    if isinstance(value, (list, tuple)):
        return "[" + ",".join(_hydra_value(v) for v in value) + "]"
    return str(value)


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.=-]+", "_", text).strip("_")[:80] or "defaults"


def make_trials(
    cfg: SweepConfig, *, out_dir: str | Path, config_dir: str | Path | None = None
) -> list[dict]:
    """Every trial of the sweep, its recipe config composed and validated.

    Returns dicts with ``index``, ``name``, ``arm`` (an :class:`Arm`), ``seed``,
    ``overrides`` and ``config`` (plain containers; ``run_dir`` under
    ``out_dir/trials``). A bad key or value raises ``ValueError`` naming the arm.
    """
    trials = []
    arms = make_arms(cfg)
    for arm in arms:
        for seed in cfg.seeds:
            index = len(trials)
            name = f"{index:03d}-{_slug(arm.name)}-seed{seed}"
            run_dir = Path(out_dir).resolve() / "trials" / name
            overrides = [*cfg.overrides, *arm.overrides, f"seed={seed}"]
            composed = _compose(config_dir, cfg.recipe, overrides, arm.name)
            composed["run_dir"] = str(run_dir)
            composed["logger"]["group"] = cfg.name
            composed["logger"]["exp_name"] = name
            make_config(composed)  # validated here, before any trial starts
            trials.append(
                {
                    "index": index,
                    "name": name,
                    "arm": arm,
                    "seed": seed,
                    "overrides": overrides,
                    "config": composed,
                }
            )
    return trials


def _compose(config_dir, recipe: str, overrides: list[str], arm: str) -> dict:
    from torchrl_pc.training.recipe import compose_recipe

    try:
        composed = compose_recipe(recipe, overrides, config_dir=config_dir)
        return OmegaConf.to_container(composed, resolve=True)
    except Exception as err:  # hydra's own errors name the override; add the arm
        msg = str(err).split("\n")[0]
        raise ValidationError(f"sweep arm {arm!r}, overrides {overrides}: {msg}") from None


def _trial(params: dict, *, trials: list[dict], torch_threads: int) -> None:
    """One trial inside Ray: train, reporting every evaluation, then the summary."""
    import torch
    from ray import tune

    from torchrl_pc.training.loop import train

    torch.set_num_threads(torch_threads)
    trial = trials[params["trial"]]
    cfg = trial["config"]

    def report(result, run):
        tune.report(
            {
                "frames": run.frames,
                "updates": run.updates,
                "wall_s": run.wall_s,
                "eval_solved": bool(result["solved"]),
                "solved": bool(run.solve.solved),
                **{f"eval_{k}": float(v) for k, v in result["summary"].items()},
                "finished": False,
            }
        )

    summary = train(cfg, cfg["run_dir"], progress=False, on_eval=report)
    last = summary["last_eval"] or summary["policy"]["metrics"]
    solved = bool(summary["solved"])
    tune.report(
        {
            "frames": summary["total_frames"],
            "updates": summary["total_updates"],
            "wall_s": summary["total_wall_time_s"],
            **{f"eval_{k}": float(v) for k, v in last.items()},
            "solved": solved,
            "time_to_solved_s": summary["wall_time_s"] if solved else math.nan,
            "frames_to_solved": summary["frames"] if solved else math.nan,
            "final_iae": float(last["mean_iae"]),
            "final_settled_fraction": float(last["settled_fraction"]),
            "policy_iae": float(summary["policy"]["metrics"]["mean_iae"]),
            "stability": summary["stability"],
            "finished": True,
        }
    )


def run_sweep(
    cfg: SweepConfig | Mapping,
    *,
    out_dir: str | Path | None = None,
    config_dir: str | Path | None = None,
) -> list[dict]:
    """Run the sweep on Ray Tune; returns the rows written to ``results.csv``.

    Parameters
    ----------
    cfg : SweepConfig or mapping
        The ``sweep`` section (validated here).
    out_dir : path, optional
        Overrides ``cfg.out_dir``.
    config_dir : path, optional
        A folder of recipe configs (default: the package's,
        :data:`torchrl_pc.recipes.CONFIG_DIR`).
    """
    try:
        import ray
        from ray import tune
    except ModuleNotFoundError as err:
        raise ValidationError(
            f"a sweep runs on Ray Tune, which is not installed ({err}): "
            "pip install 'torchrl-pc[ray]'"
        ) from None

    cfg = make_sweep_config(cfg)
    if cfg.name is None:
        cfg.name = time.strftime("sweep-%Y%m%d-%H%M%S")
    out = Path(out_dir or cfg.out_dir or Path("sweeps") / cfg.name).resolve()
    out.mkdir(parents=True, exist_ok=True)
    trials = make_trials(cfg, config_dir=config_dir, out_dir=out)
    print(
        f"sweep {cfg.name}: {len(trials)} trials ({len(trials) // len(cfg.seeds)} arms x "
        f"{len(cfg.seeds)} seeds) -> {out}"
    )

    started = _start_ray(ray, cfg)
    try:
        grid = _tuner(tune, cfg, trials, out).fit()
    finally:
        if started:
            ray.shutdown()
    rows, curves = _collect(grid, trials, cfg)
    _write_csv(out / "results.csv", rows)
    _write_csv(out / "curves.csv", curves)
    best = _best_arm(rows, cfg, trials)
    with open(out / "best_config.yaml", "w") as f:
        f.write(OmegaConf.to_yaml(OmegaConf.create(best)))
    print(f"results: {out / 'results.csv'}\nbest:    {out / 'best_config.yaml'} ({best['arm']})")
    return rows


def _start_ray(ray, cfg: SweepConfig) -> bool:
    """Start Ray unless it runs already (then True: the sweep shuts it down after):
    ``sweep.address`` an existing cluster with its own resources, else a new local
    instance on every core, never one found running or named by ``RAY_ADDRESS``."""
    if ray.is_initialized():
        return False
    os.environ.setdefault("RAY_DEDUP_LOGS", "0")
    if cfg.address:
        ray.init(address=cfg.address, log_to_driver=cfg.verbose > 1)
    else:
        ray.init(
            address="local",
            num_cpus=os.cpu_count(),
            include_dashboard=False,
            log_to_driver=cfg.verbose > 1,
            logging_level="WARNING",
        )
    return True


def _tuner(tune, cfg: SweepConfig, trials: list[dict], out: Path):
    """Ray Tune's ``Tuner`` over the trials (a grid over their indices), with ASHA when
    ``sweep.scheduler=asha``."""
    scheduler = None
    if cfg.scheduler == "asha":
        from ray.tune.schedulers import ASHAScheduler

        scheduler = ASHAScheduler(
            time_attr="frames",
            metric=cfg.metric,
            mode=cfg.mode,
            # past every budget: a trial that runs its budget ends by itself, with its summary
            max_t=max(t["config"]["collector"]["total_frames"] for t in trials) + 1,
            grace_period=cfg.grace_frames,
            reduction_factor=cfg.reduction_factor,
        )
    trainable = tune.with_resources(
        tune.with_parameters(_trial, trials=trials, torch_threads=cfg.torch_threads),
        {"cpu": cfg.cpus_per_trial},
    )
    return tune.Tuner(
        trainable,
        param_space={"trial": tune.grid_search([t["index"] for t in trials])},
        tune_config=tune.TuneConfig(
            scheduler=scheduler,
            max_concurrent_trials=cfg.max_concurrent,
            # Every trial asks for the same resources, so a finished trial's worker
            # (torch and torchrl imported) runs the next one instead of a new process.
            reuse_actors=True,
        ),
        run_config=tune.RunConfig(
            name=cfg.name, storage_path=str(out / "ray"), verbose=cfg.verbose
        ),
    )


def _collect(grid, trials: list[dict], cfg: SweepConfig) -> tuple[list[dict], list[dict]]:
    rows, curves = [], []
    keys = list(cfg.params)
    for result in grid:
        t = trials[result.config["trial"]]
        m = result.metrics or {}
        done = bool(m.get("finished"))
        row = {"trial": t["name"], "arm": t["arm"].name, "seed": t["seed"]}
        row.update({k: t["arm"].values.get(k) for k in keys})
        row.update({c: m.get(c) for c in RESULT_COLUMNS})
        row["total_frames"] = m.get("frames")
        row["total_wall_time_s"] = m.get("wall_s")
        if not done:  # stopped by the scheduler (or failed): what it had reported
            row["final_iae"] = m.get("eval_mean_iae")
            row["final_settled_fraction"] = m.get("eval_settled_fraction")
        row["solved"] = bool(m.get("solved", False))
        row["stopped_early"] = not done and result.error is None
        row["error"] = "" if result.error is None else str(result.error).split("\n")[0][:200]
        row["overrides"] = " ".join(t["overrides"])
        row["run_dir"] = t["config"]["run_dir"]
        rows.append(row)
        df = result.metrics_dataframe
        if df is not None and len(df):
            for rec in df.to_dict("records"):
                if rec.get("finished"):
                    continue
                curves.append(
                    {
                        "trial": t["name"],
                        "arm": t["arm"].name,
                        "seed": t["seed"],
                        "frames": rec.get("frames"),
                        "wall_s": rec.get("wall_s"),
                        **{k: rec.get(k) for k in _CURVE_KEYS},
                    }
                )
    rows.sort(key=lambda r: r["trial"])
    curves.sort(key=lambda r: (r["trial"], r["frames"]))
    return rows, curves


_CURVE_KEYS = (
    "eval_solved",
    "eval_mean_iae",
    "eval_settled_fraction",
    "eval_mean_settling_step",
    "eval_mean_final_error",
)


def _best_arm(rows: list[dict], cfg: SweepConfig, trials: list[dict]) -> dict:
    """Most seeds solved, then the median of the final ``metric`` (per ``mode``)."""
    metric_col = {"eval_mean_iae": "final_iae", "eval_settled_fraction": "final_settled_fraction"}
    col = metric_col.get(cfg.metric)
    sign = 1.0 if cfg.mode == "min" else -1.0
    by_arm: dict[str, list[dict]] = {}
    for r in rows:
        by_arm.setdefault(r["arm"], []).append(r)

    def score(arm_rows):
        vals = [float(r[col]) for r in arm_rows if col and r.get(col) is not None]
        vals = [v for v in vals if math.isfinite(v)]
        med = statistics.median(vals) if vals else math.inf
        return (-sum(r["solved"] for r in arm_rows), sign * med if vals else math.inf)

    name = min(by_arm, key=lambda a: score(by_arm[a]))
    first = next(t for t in trials if t["arm"].name == name)
    solved, med = score(by_arm[name])
    return {
        "arm": name,
        "overrides": [*cfg.overrides, *first["arm"].overrides],
        "solved_seeds": f"{-solved}/{len(by_arm[name])}",
        f"median_{col or cfg.metric}": None if math.isinf(med) else sign * med,
        "config": {k: v for k, v in first["config"].items() if k != "run_dir"},
    }


def _write_csv(path: Path, rows: list[dict]) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    fields = list(dict.fromkeys(k for r in rows for k in r)) if rows else ["trial"]
    with open(tmp, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=fields)
        w.writeheader()
        w.writerows(rows)
    tmp.replace(path)


ConfigStore.instance().store(name=SWEEP_SCHEMA_NAME, node={"sweep": SweepConfig})
