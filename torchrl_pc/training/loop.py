"""The DDPG training loop (Algorithm 1 of the paper) over a batched env.

``train(cfg, run_dir)``: build the blocks, fill the replay memory with a random
policy, then repeat: collect ``frames_per_batch`` transitions from N plants,
make ``updates_per_batch`` DDPG updates (critic, actor through the inverted
gradients, priorities, targets), anneal exploration and the PER exponent, and
evaluate the solved criterion every ``eval.every_frames``. Writes
``summary.json``, ``checkpoint.pt``, ``policy.pt`` and ``response.png`` into the
run directory; ``resume`` continues from a checkpoint with the same numbers an
uninterrupted run gives.
"""

from __future__ import annotations

import contextlib
import copy
import csv
import json
import math
import time
from collections.abc import Mapping
from pathlib import Path

import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModule, TensorDictSequential
from torchrl.envs.utils import ExplorationType, set_exploration_type
from torchrl.modules import RandomPolicy
from tqdm.auto import tqdm

from torchrl_pc.agents.ddpg import NoiseSchedule, make_agent, make_loss, make_target_updater
from torchrl_pc.agents.integral_trim import IntegralTrim, TrimmedActor, trim_settings
from torchrl_pc.evaluation.criterion import criterion_for
from torchrl_pc.evaluation.plots import plot_responses, plt
from torchrl_pc.training.builders import (
    agent_config,
    make_collector,
    make_environment,
    make_optimizers,
    make_plant_from_config,
    make_replay_buffer,
    to_plain,
)
from torchrl_pc.training.checkpoint import (
    atomic_save,
    load_checkpoint,
    load_replay_state,
    replay_state,
    save_checkpoint,
)
from torchrl_pc.training.export import export_policy
from torchrl_pc.training.logging import make_logger, log_figure

__all__ = ["train", "REPLAY_KEYS"]

#: What a transition keeps in the replay memory.
REPLAY_KEYS = (
    "observation",
    "action",
    ("next", "observation"),
    ("next", "reward"),
    ("next", "done"),
    ("next", "terminated"),
)


def _sec(cfg, name):
    v = cfg.get(name) if isinstance(cfg, Mapping) else getattr(cfg, name, None)
    return to_plain(v) if v is not None else {}


def _json_default(o):
    if isinstance(o, torch.Tensor):
        return o.tolist()
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def train(cfg, run_dir: str | Path, *, progress: bool = True) -> dict:
    """Train DDPG as configured; returns the summary also written to ``summary.json``.

    Parameters
    ----------
    cfg : DictConfig or mapping
        Sections ``plant``, ``env``, ``agent``, ``loss``, ``optim``, ``replay``,
        ``collector``, ``eval``, ``logger`` and the keys ``seed`` and ``resume``
        (see ``recipes/config/ddpg_siso.yaml``, where each is explained).
    run_dir : path
        Where the run writes its files.
    progress : bool
        Show a tqdm progress bar.
    """
    cfg = to_plain(cfg)
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    seed = int(cfg.get("seed", 0))
    ecfg, lcfg, ocfg = _sec(cfg, "env"), _sec(cfg, "loss"), _sec(cfg, "optim")
    rcfg, ccfg, vcfg = _sec(cfg, "replay"), _sec(cfg, "collector"), _sec(cfg, "eval")
    resume, init_from = cfg.get("resume"), cfg.get("init_from")
    if resume and init_from:
        raise ValueError(
            "give resume (continue a run) or init_from (start from its policy), not both"
        )

    torch.manual_seed(seed)
    plant = make_plant_from_config(_sec(cfg, "plant"))
    env = make_environment(plant, ecfg, seed=seed)
    acfg = agent_config(_sec(cfg, "agent"))
    agent = make_agent(env, acfg)
    loss = make_loss(
        agent, gamma=float(lcfg.get("gamma", 0.9)), loss_function=lcfg.get("loss_function", "l2")
    )
    updater = make_target_updater(
        loss,
        kind=lcfg.get("target_update", "soft"),
        tau=float(lcfg.get("tau", 0.005)),
        hard_every=int(lcfg.get("hard_every", 500)),
    )
    opt_actor, opt_critic = make_optimizers(
        loss,
        actor_lr=float(ocfg.get("actor_lr", 1e-3)),
        critic_lr=float(ocfg.get("critic_lr", 1e-3)),
        critic_weight_decay=float(ocfg.get("critic_weight_decay", 0.0)),
    )
    grad_clip = ocfg.get("grad_clip")
    lr_after_solve = float(ocfg.get("lr_after_solve", 1.0))
    sigma_after_solve = vcfg.get("sigma_after_solve")  # cap exploration once solved (or None)
    if not 0 < lr_after_solve <= 1:
        raise ValueError(f"optim.lr_after_solve must be in (0, 1], got {lr_after_solve}")
    prioritized = bool(rcfg.get("prioritized", True))
    rb = make_replay_buffer(
        size=int(rcfg.get("size", 100_000)),
        batch_size=int(rcfg.get("batch_size", 128)),
        prioritized=prioritized,
        alpha=float(rcfg.get("alpha", 0.6)),
        beta=float(rcfg.get("beta", 0.4)),
        seed=seed,
    )
    beta0, beta1 = float(rcfg.get("beta", 0.4)), float(rcfg.get("beta_end", 1.0))
    beta_frames = max(int(rcfg.get("beta_anneal_frames", 50_000)), 1)
    noise_sched = NoiseSchedule(agent.noise, acfg)
    criterion = criterion_for(plant)
    eval_env_kwargs = {
        k: ecfg[k]
        for k in (
            "include_setpoint",
            "include_error",
            "history_y",
            "history_u",
            "reward",
            "reward_c",
            "epsilon",
            "reward_precision",
        )
        if k in ecfg
    }
    eval_env = criterion.make_env(plant, **eval_env_kwargs)
    trim = _trim_config(vcfg)

    def deployed(action_fn):
        """The controller the criterion judges: the actor, inside the trim when configured."""
        if trim is None:
            return action_fn
        return IntegralTrim(
            action_fn, eval_env.observation_layout, **trim_settings(trim, eval_env.y_box)
        )

    deployed(agent.actor_net.action)  # a bad trim setting fails here, not at the first evaluation
    collect_policy, trimmed_actor = agent.policy, None
    if ccfg.get("trim", False):  # collect with the actor inside its trim (behaviour policy only)
        if trim is None:
            raise ValueError("collector.trim needs eval.trim_gain (the trim to collect with)")
        trimmed_actor = TrimmedActor(
            agent.actor_net, env.observation_layout, **trim_settings(trim, env.y_box)
        )
        collect_policy = TensorDictSequential(
            TensorDictModule(
                trimmed_actor, in_keys=["observation", "is_init"], out_keys=["action"]
            ),
            agent.noise,
        )

    frames_per_batch = int(ccfg.get("frames_per_batch", 256))
    updates_per_batch = int(ccfg.get("updates_per_batch", 32))
    total_frames = int(ccfg.get("total_frames", 200_000))
    init_random_frames = int(ccfg.get("init_random_frames", 1024))
    eval_every = int(vcfg.get("every_frames", 2048))
    stop_when_solved = bool(vcfg.get("stop_when_solved", True))
    evals_after_solve = int(vcfg.get("evals_after_solve", 0))
    max_wall = vcfg.get("max_wall_time_s")
    eval_policy = vcfg.get("policy", "live")
    figure_every = max(int(vcfg.get("figure_every", 10)), 1)  # a figure costs ~0.3 s
    if eval_policy not in ("live", "target"):
        raise ValueError(f"eval.policy must be 'live' or 'target', got {eval_policy!r}")
    keep = vcfg.get("keep", "last_solved")
    if keep not in ("last_solved", "best_solved"):
        raise ValueError(f"eval.keep must be 'last_solved' or 'best_solved', got {keep!r}")

    def eval_weights():
        """Evaluate (and export) the live actor, or the slowly moving target actor."""
        if eval_policy == "target":
            return loss.target_actor_network_params.to_module(agent.actor)
        return contextlib.nullcontext()

    c = {
        "frames": 0,
        "updates": 0,
        "evals": 0,
        "next_eval": eval_every,
        "elapsed_s": 0.0,
        "first_solved_frames": None,
        "first_solved_wall_s": None,
        "first_solved_updates": None,
        "evals_after_solve": 0,
        "solved_after_solve": 0,
        "last_metrics": None,
        "policy_source": None,
        "best_key": None,
        "sigma_cap": None,
    }
    best_actor = None
    history: list[dict] = []  # one row per collected batch; evaluation columns when evaluated
    t_start = time.perf_counter()

    if resume:
        ck = load_checkpoint(resume)
        agent.actor_net.load_state_dict(ck["actor"])
        agent.critic_net.load_state_dict(ck["critic"])
        loss.load_state_dict(ck["loss"])
        opt_actor.load_state_dict(ck["opt_actor"])
        opt_critic.load_state_dict(ck["opt_critic"])
        if hasattr(updater, "counter") and "updater_counter" in ck:
            updater.counter = int(ck["updater_counter"])
        load_replay_state(rb, ck["replay"])
        c.update(ck["counters"])
        history = list(ck.get("history", []))
        noise_sched.limit(c.get("sigma_cap"))
        noise_sched.update(c["frames"])
        if ck.get("best_actor") is not None:
            best_actor = ck["best_actor"]
        t_start -= c["elapsed_s"]
    else:
        if init_from:  # online re-learning: start from a trained run's networks and targets
            _init_networks(agent, loss, init_from)
        # Algorithm 1, line 2: fill the replay memory with a random policy.
        if init_random_frames > 0:
            prefill_env = make_environment(plant, ecfg, seed=seed + 10_000)
            steps = math.ceil(init_random_frames / prefill_env.n_envs)
            with torch.no_grad():
                data = prefill_env.rollout(
                    steps, RandomPolicy(prefill_env.action_spec), break_when_any_done=False
                )
            rb.extend(data.reshape(-1).select(*REPLAY_KEYS))

    agent.actor_net.eval()
    collector = make_collector(env, collect_policy, frames_per_batch=frames_per_batch)
    if resume:  # the collector reset the env and drew noise on construction: restore after it
        env.load_state_tensors(ck["env"])
        collector._carrier = TensorDict(ck["carrier"], batch_size=env.batch_size)
        if trimmed_actor is not None:
            trimmed_actor.state = ck.get("trim_state")
        torch.set_rng_state(ck["rng"])

    logger = make_logger(_sec(cfg, "logger"), run_dir, cfg)
    bar = tqdm(
        total=total_frames,
        initial=c["frames"],
        disable=not progress,
        unit="frame",
        dynamic_ncols=True,
        desc="ddpg",
    )
    stop_reason = "total_frames"

    def save_all():
        c["elapsed_s"] = time.perf_counter() - t_start
        save_checkpoint(
            run_dir / "checkpoint.pt",
            {
                "actor": agent.actor_net.state_dict(),
                "critic": agent.critic_net.state_dict(),
                "loss": loss.state_dict(),
                "opt_actor": opt_actor.state_dict(),
                "opt_critic": opt_critic.state_dict(),
                "updater_counter": int(getattr(updater, "counter", 0)),
                "replay": replay_state(rb),
                "env": env.state_tensors(),
                "carrier": collector._carrier.to_dict(),
                "trim_state": None if trimmed_actor is None else trimmed_actor.state,
                "rng": torch.get_rng_state(),
                "counters": dict(c),
                "best_actor": best_actor,
                "config": cfg,
                "history": history,
            },
        )
        _write_history(run_dir / "history.csv", history)

    try:
        with set_exploration_type(ExplorationType.RANDOM):
            it = iter(collector)
        while c["frames"] < total_frames:
            with set_exploration_type(ExplorationType.RANDOM):
                data = next(it)
            c["frames"] += data.numel()
            rb.extend(data.reshape(-1).select(*REPLAY_KEYS))
            bar.update(data.numel())

            agent.actor_net.train(), agent.critic_net.train()
            for _ in range(updates_per_batch):
                sample = rb.sample()
                out = loss(sample)
                opt_critic.zero_grad(set_to_none=True)
                opt_actor.zero_grad(set_to_none=True)
                (out["loss_value"] + out["loss_actor"]).backward()
                if grad_clip:
                    torch.nn.utils.clip_grad_norm_(opt_critic.param_groups[0]["params"], grad_clip)
                    torch.nn.utils.clip_grad_norm_(opt_actor.param_groups[0]["params"], grad_clip)
                opt_critic.step()
                opt_actor.step()
                if prioritized:
                    rb.update_tensordict_priority(sample)
                updater.step()
                c["updates"] += 1
            agent.actor_net.eval(), agent.critic_net.eval()
            sigma = noise_sched.update(c["frames"])
            if prioritized:
                rb.sampler._beta = beta0 + min(c["frames"] / beta_frames, 1.0) * (beta1 - beta0)

            row = {
                "frames": c["frames"],
                "updates": c["updates"],
                "wall_s": round(time.perf_counter() - t_start, 4),
                "train_reward": float(data["next", "reward"].mean()),
                "sigma": sigma,
                "loss_value": out["loss_value"].item(),
                "loss_actor": out["loss_actor"].item(),
            }
            history.append(row)
            if logger is not None:
                step = c["frames"]
                logger.log_scalar("train/reward", row["train_reward"], step)
                logger.log_scalar("train/loss_value", row["loss_value"], step)
                logger.log_scalar("train/loss_actor", row["loss_actor"], step)
                logger.log_scalar("train/sigma", sigma, step)
                logger.log_scalar("train/updates", c["updates"], step)

            if c["frames"] >= c["next_eval"]:
                c["next_eval"] += eval_every
                c["evals"] += 1
                with eval_weights():  # the live actor, or the target actor's weights in it
                    result = criterion.evaluate(
                        deployed(agent.actor_net.action), plant, env=eval_env
                    )
                    m = dict(result["summary"])
                    c["last_metrics"] = m
                    row.update({f"eval_{k}": float(v) for k, v in m.items()})
                    wall = time.perf_counter() - t_start
                    if result["solved"]:
                        if c["first_solved_frames"] is None:
                            c["first_solved_frames"], c["first_solved_wall_s"] = c["frames"], wall
                            c["first_solved_updates"] = c["updates"]
                            for opt in (opt_actor, opt_critic):  # protect what meets the spec
                                for group in opt.param_groups:
                                    group["lr"] *= lr_after_solve
                            if sigma_after_solve is not None:
                                noise_sched.limit(sigma_after_solve)
                                c["sigma_cap"] = sigma_after_solve
                        else:
                            c["evals_after_solve"] += 1
                            c["solved_after_solve"] += 1
                        src = c["policy_source"]
                        if (
                            keep == "last_solved"
                            or not src
                            or not src["solved"]
                            or m["mean_iae"] < src.get("iae", math.inf)
                        ):
                            best_actor = _keep_policy(
                                agent, c, run_dir, solved=True, iae=m["mean_iae"]
                            )
                    else:
                        if c["first_solved_frames"] is not None:
                            c["evals_after_solve"] += 1
                        key = [m["settled_fraction"], -m["mean_iae"]]
                        if c["policy_source"] is None or (
                            not c["policy_source"]["solved"] and key > c["best_key"]
                        ):
                            c["best_key"] = key
                            best_actor = _keep_policy(
                                agent, c, run_dir, solved=False, iae=m["mean_iae"]
                            )
                if logger is not None:
                    for k, v in m.items():
                        logger.log_scalar(f"eval/{k}", float(v), c["frames"])
                    if result["solved"] or c["evals"] % figure_every == 1 or figure_every == 1:
                        fig = plot_responses(
                            {"ddpg": result["traj"]},
                            dt=plant.dt,
                            time_unit=plant.time_unit,
                            title=f"frames {c['frames']}",
                        )
                        log_figure(logger, "eval/response", fig, c["frames"], run_dir)
                        plt.close(fig)
                bar.set_postfix(
                    updates=c["updates"],
                    settled=f"{m['settled_fraction']:.2f}",
                    iae=f"{m['mean_iae']:.2f}",
                    solved=result["solved"],
                )
                if c["first_solved_frames"] is not None:
                    if stop_when_solved and c["evals_after_solve"] >= evals_after_solve:
                        stop_reason = "solved"
                        break
            if max_wall is not None and time.perf_counter() - t_start > float(max_wall):
                stop_reason = "max_wall_time_s"
                break
        save_all()
    finally:
        bar.close()
        collector.shutdown()

    summary = _write_outputs(
        run_dir,
        c,
        plant,
        env,
        criterion,
        agent,
        best_actor,
        stop_reason,
        eval_env,
        eval_env_kwargs,
        deployed,
        trim,
    )
    if logger is not None:
        for k in ("solved", "wall_time_s", "frames", "updates"):
            logger.log_scalar(f"summary/{k}", float(summary[k]), c["frames"])
        if hasattr(logger, "experiment") and hasattr(logger.experiment, "finish"):
            logger.experiment.finish()
    return summary


HISTORY_COLUMNS = (
    "frames",
    "updates",
    "wall_s",
    "train_reward",
    "sigma",
    "loss_value",
    "loss_actor",
    "eval_solved",
    "eval_settled_fraction",
    "eval_mean_iae",
    "eval_mean_settling_step",
    "eval_mean_final_error",
)


def _write_history(path: Path, rows: list[dict]) -> None:
    def write(_, p):
        with open(p, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=HISTORY_COLUMNS, extrasaction="ignore")
            w.writeheader()
            w.writerows(rows)

    atomic_save(None, path, saver=write)


def _keep_policy(agent, c: dict, run_dir: Path, *, solved: bool, iae: float) -> dict:
    """Export the current actor as ``policy.pt``, record where it came from, return its weights."""
    c["policy_source"] = {"frames": c["frames"], "solved": solved, "iae": iae}
    export_policy(agent.actor_net, run_dir / "policy.pt")
    return copy.deepcopy(agent.actor_net.state_dict())


def _init_networks(agent, loss, source) -> None:
    """Load actor, critic and their targets from the checkpoint of a trained run."""
    ck = load_checkpoint(source)
    try:
        agent.actor_net.load_state_dict(ck["actor"])
        agent.critic_net.load_state_dict(ck["critic"])
        loss.load_state_dict(ck["loss"])
    except RuntimeError as err:
        raise ValueError(
            f"init_from={source}: its networks do not fit this run's observation and action "
            f"layout or network sizes (train with the same env and agent sections): {err}"
        ) from err


def _trim_config(vcfg: dict) -> dict | None:
    """``eval.trim_gain`` (None: no trim) and ``eval.trim_window`` as the summary records them."""
    gain = vcfg.get("trim_gain")
    if gain is None:
        return None
    return {"gain": float(gain), "window": float(vcfg.get("trim_window", 0.1))}


def _write_outputs(
    run_dir,
    c,
    plant,
    env,
    criterion,
    agent,
    best_actor,
    stop_reason,
    eval_env,
    eval_env_kwargs,
    deployed,
    trim,
) -> dict:
    if best_actor is None:  # never evaluated: evaluate and export the final policy
        final = criterion.evaluate(deployed(agent.actor_net.action), plant, env=eval_env)
        c["last_metrics"] = dict(final["summary"])
        best_actor = _keep_policy(
            agent, c, run_dir, solved=final["solved"], iae=c["last_metrics"]["mean_iae"]
        )
    # The exported policy's own evaluation, for the summary and the figure.
    actor = copy.deepcopy(agent.actor_net)
    actor.load_state_dict(best_actor)
    actor.eval()
    policy_eval = criterion.evaluate(deployed(actor.action), plant, env=eval_env)
    fig = plot_responses(
        {"ddpg": policy_eval["traj"]},
        dt=plant.dt,
        time_unit=plant.time_unit,
        title=f"policy.pt on the {criterion.name} criterion",
    )
    fig.savefig(run_dir / "response.png", dpi=110)
    plt.close(fig)
    solved = c["first_solved_frames"] is not None
    summary = {
        "solved": solved,
        "wall_time_s": c["first_solved_wall_s"] if solved else c["elapsed_s"],
        "frames": c["first_solved_frames"] if solved else c["frames"],
        "updates": c["first_solved_updates"] if solved else c["updates"],
        "total_frames": c["frames"],
        "total_updates": c["updates"],
        "total_wall_time_s": c["elapsed_s"],
        "evaluations": c["evals"],
        "stop_reason": stop_reason,
        "evals_after_solve": c["evals_after_solve"],
        "stability": (
            c["solved_after_solve"] / c["evals_after_solve"] if c["evals_after_solve"] else None
        ),
        "last_eval": c["last_metrics"],
        "policy": {
            "path": "policy.pt",
            **(c["policy_source"] or {}),
            "metrics": policy_eval["summary"],
        },
        "plant": {
            "name": plant.name,
            "dt": plant.dt,
            "time_unit": plant.time_unit,
            "A": plant.A.tolist(),
            "B": plant.B.tolist(),
            "C": plant.C.tolist(),
            "D": plant.D.tolist(),
            "u_bounds": [env.u_box.low.tolist(), env.u_box.high.tolist()],
            "y_bounds": [env.y_box.low.tolist(), env.y_box.high.tolist()],
        },
        "observation_layout": {k: [v.start, v.stop] for k, v in env.observation_layout.items()},
        "criterion": criterion.name,
        "eval_env": eval_env_kwargs,
        "trim": trim,
    }
    atomic_save(
        summary,
        run_dir / "summary.json",
        saver=lambda obj, p: Path(p).write_text(json.dumps(obj, indent=2, default=_json_default)),
    )
    return summary
