"""pc-gym's CSTR task: this project's pipeline against SB3 SAC and DDPG on pc-gym's own env,
each scored against an NMPC oracle on the same task.

Run:  python benchmarks/compare_pcgym_task.py [--seeds 0] [--sb3-seeds 1] [--budget 300]
      [--sb3-steps 50000] [--algos SAC DDPG] [--eval-every 2000] [--jobs 2]
      [--nmpc-iter 10] [--overrides KEY=VALUE ...] [--results docs/results/pcgym_cstr_task.json]
      python benchmarks/compare_pcgym_task.py --from <a recorded run's JSON> --results <file>

The task is the CSTR case study of pc-gym's paper (``PCGYM_CSTR_TASK``, its
``cstr_train.py``): from ``x0 = [Ca, T] = [0.8, 330]`` (not a rest point), 59 actions of
26/60 min (pc-gym's episode of ``N = 60``), a concentration setpoint of 0.85, 0.9, then
0.87 mol/L for 20 samples each, the coolant temperature in [295, 302] K. Its cost is
pc-gym's setpoint-tracking reward negated and summed over the episode::

    J = sum_k 1e3 ((Ca[k] - sp[k]) / 0.3)^2 + 0.1 ((Tc[k] - Tc[k-1]) / 7)^2

(errors relative to pc-gym's observation box of Ca, moves to its action box; the first
move is free). Every controller is scored by the same function on the same episode, with
no measurement noise.

- Oracle: :class:`~torchrl_pc.baselines.nmpc.NMPCController` on the true model, horizon
  17 (pc-gym's oracle horizon), its stage cost the task's own (output weight 1 on the
  box, move weight 1e-4 of it, as ``J``), started from the task's state. pc-gym's own
  oracle (do-mpc with IPOPT, ``N = 17``, ``R = 1e-8``, which minimises its own
  quadratic, not ``J``) is scored beside it where pc-gym is installed.
- torchrl-pc: ``torchrl-pc train plant=cstr`` with every recipe default (it trains on its
  wide-range criterion from rest starts, not on this task, and observes the concentration
  only), or with ``--overrides``; at each of its evaluations the deployed controller
  (actor inside its trim) is scored on the task.
- SB3 SAC and DDPG (the ``sb3`` extra) on pc-gym's own ``cstr`` env with its paper's
  settings: normalised actions and observations ``[Ca, T, setpoint]``, 0.1 %
  measurement noise, its reward above, learning rates 0.01 (SAC) and 0.001 (DDPG),
  ``--sb3-steps`` steps (the paper: 50,000); scored every ``--eval-every`` steps on
  pc-gym's env without noise.

Each run has one CPU thread and ``--budget`` seconds; the scoring's own time is left out
of every wall time. Prints per run the wall time and plant steps until the task cost
first comes within 10 % of the oracle's (and within 30 %), and the final gap
``J / J_oracle - 1`` (for this project's runs the controller the run deploys, for SB3's
the last policy).
Targets: torchrl-pc >= 50x less wall time to that threshold than the faster SB3
algorithm, and a smaller final gap. ``--results`` writes the tables (runs, seeds, targets)
and the raw numbers to a results file for ``docs/benchmarks/compare_pcgym_task.md``
(``tools/results_pages.py``); ``--from`` renders that file from a recorded run's numbers
(a results file, or the JSON the script wrote before results files) with that run's
provenance, without running anything.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import multiprocessing as mp
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from provenance import write_results  # noqa: E402  (benchmarks/provenance.py)
from torchrl_pc.plants import PCGYM_CSTR_TASK as TASK  # noqa: E402

#: pc-gym's episode: ``N`` samples, ``N - 1`` actions.
STEPS = TASK["N"] - 1
#: The setpoint at each sample, 0 .. N - 1.
SETPOINTS = np.repeat(TASK["setpoints"], TASK["N"] // len(TASK["setpoints"]))
#: pc-gym's observation box of Ca and action box of Tc (the task's normalisation).
CA_BOX, TC_BOX = (0.7, 1.0), TASK["u_bounds"]
OUTPUT_WEIGHT, MOVE_WEIGHT = 1e3, 0.1
#: Within this factor of the oracle's cost counts as reached (the issue's 10 %), and a
#: looser level, within 30 %, for when none reaches that.
THRESHOLD, LOOSE = 1.1, 1.3


def task_cost(ca: np.ndarray, tc: np.ndarray) -> float:
    """``J`` of one episode: ``ca [STEPS]`` the concentration after each action (samples
    1 .. STEPS), ``tc [STEPS]`` the actions applied (samples 0 .. STEPS - 1)."""
    ca, tc = np.asarray(ca, dtype=float).reshape(-1), np.asarray(tc, dtype=float).reshape(-1)
    if ca.shape != (STEPS,) or tc.shape != (STEPS,):
        raise ValueError(f"need {STEPS} samples of Ca and Tc, got {ca.shape} and {tc.shape}")
    e = (ca - SETPOINTS[1 : STEPS + 1]) / (CA_BOX[1] - CA_BOX[0])
    du = np.diff(tc) / (TC_BOX[1] - TC_BOX[0])
    return float(OUTPUT_WEIGHT * np.sum(e**2) + MOVE_WEIGHT * np.sum(du**2))


# ---------------------------------------------------------------- this project's side
def task_env(plant, **observation):
    """One copy of the plant on the task: the setpoint schedule, ``STEPS`` actions."""
    from torchrl_pc.envs import ProcessControlEnv, SetpointSchedule

    n = TASK["N"] // len(TASK["setpoints"])
    schedule = SetpointSchedule([n, 2 * n], list(TASK["setpoints"][1:]))
    return ProcessControlEnv(
        plant, batch_size=[1], settle_steps=0, max_steps=STEPS, schedule=schedule, **observation
    )


def run_task(policy, env) -> tuple[float, dict]:
    """``policy`` (``obs [1, obs_dim] -> u [1, n_u]``, ``reset`` called first if it has
    one) on the task from its state; returns ``J`` and the trajectory."""
    import torch

    if hasattr(policy, "reset"):
        policy.reset(1)
    td = env.reset_to(x0=list(TASK["x0"]), y_set=[TASK["setpoints"][0]])
    ca, tc = [], []
    with torch.no_grad():
        for _ in range(STEPS):
            a = torch.as_tensor(policy(td["observation"]), dtype=torch.float32).reshape(1, -1)
            td = env.step(td.empty().set("action", a))["next"]
            ca.append(float(td["y"][0, 0])), tc.append(float(td["u"][0, 0]))
    return task_cost(ca, tc), {"Ca": ca, "Tc": tc}


class _StartAt:
    """The NMPC oracle told the task's initial state (it otherwise assumes a rest start)."""

    def __init__(self, nmpc, x0):
        self.nmpc, self.x0 = nmpc, x0

    def reset(self, n_envs=None):
        self.nmpc.reset(n_envs, x0=self.x0)

    def __call__(self, obs):
        return self.nmpc(obs)


def oracle(nmpc_iter: int) -> dict:
    """The NMPC oracle's ``J`` on the task (and pc-gym's own oracle's, where installed)."""
    import torch

    from torchrl_pc.baselines.nmpc import NMPCController
    from torchrl_pc.plants import cstr

    torch.set_num_threads(1)
    plant = cstr()
    nmpc = NMPCController(plant, horizon=17, move_penalty=1e-4, max_iter=nmpc_iter)
    start = time.perf_counter()
    cost, _ = run_task(_StartAt(nmpc, torch.tensor([TASK["x0"]], dtype=torch.float64)),
                       task_env(plant))  # fmt: skip
    out = {"nmpc": {"cost": cost, "eval_s": time.perf_counter() - start}}
    if importlib.util.find_spec("pcgym") is not None:
        from pcgym import make_env
        from pcgym.oracle import oracle as pcgym_oracle

        start = time.perf_counter()
        params = pcgym_params(noise=False)
        try:
            mpc = pcgym_oracle(make_env(params), params, {"N": 17, "R": np.array([[1e-8]])})
            x, u = mpc.mpc()
        except Exception as err:  # its oracle against the installed do-mpc: say so, go on
            print(f"pc-gym's oracle failed: {type(err).__name__}: {err}")
        else:
            out["pcgym"] = {
                "cost": task_cost(x[0, :STEPS], u[0, :STEPS]),
                "eval_s": time.perf_counter() - start,
            }
    return out


def run_ours(seed: int, budget: float, overrides: tuple[str, ...] = ()) -> dict:
    import torch

    from torchrl_pc.training import compose_recipe, train

    torch.set_num_threads(1)
    cfg = compose_recipe("ddpg_siso", [
        "plant=cstr", f"seed={seed}", "logger.backend=none", f"eval.max_wall_time_s={budget}",
        *overrides,
    ])  # fmt: skip
    curve, scoring = [], [0.0]
    envs = {}

    def score(result, run):
        start = time.perf_counter()
        if "task" not in envs:  # built once, with the run's observation
            envs["task"] = task_env(run.plant, **run.judge.eval_env.observation_options)
        cost, _ = run_task(run.judge.deployed(run.agent.actor_net.controller()), envs["task"])
        curve.append((run.frames, run.wall_s - scoring[0], cost))
        scoring[0] += time.perf_counter() - start

    with tempfile.TemporaryDirectory() as d:
        summary = train(cfg, Path(d) / "run", progress=False, on_eval=score)
        from torchrl_pc.evaluation.report import deployed_controller
        from torchrl_pc.plants import cstr

        deployed, _ = run_task(
            deployed_controller(Path(d) / "run"), task_env(cstr(), **summary["eval_env"])
        )
    return {
        "curve": curve,
        "deployed_cost": deployed,
        "solved": summary["solved"],
        "frames": summary["frames"],
    }


# ---------------------------------------------------------------- pc-gym + SB3's side
def pcgym_reward(env, x, u, con) -> float:
    """pc-gym's paper reward for its CSTR task: minus the task's stage cost, the error at
    the sample reached (``env.t`` has moved on), the move from the last action."""
    i = env.model.info()["states"].index("Ca")
    lo, hi = env.env_params["o_space"]["low"][i], env.env_params["o_space"]["high"][i]
    e = (x[i] - env.SP["Ca"][env.t]) / (hi - lo)
    a_lo, a_hi = env.env_params["a_space"]["low"], env.env_params["a_space"]["high"]
    last = getattr(env, "u_prev", u)
    env.u_prev = u
    du = (np.asarray(u) - np.asarray(last)) / (a_hi - a_lo)
    return -float(OUTPUT_WEIGHT * e**2 + MOVE_WEIGHT * np.sum(du**2))


def pcgym_params(*, noise: bool) -> dict:
    """pc-gym's ``cstr`` env with its paper's settings for the task."""
    return {
        "N": TASK["N"],
        "tsim": TASK["tsim"],
        "SP": {"Ca": [float(s) for s in SETPOINTS]},
        "o_space": {
            "low": np.array([CA_BOX[0], 300, 0.8]),
            "high": np.array([CA_BOX[1], 350, 0.9]),
        },
        "a_space": {"low": np.array([TC_BOX[0]]), "high": np.array([TC_BOX[1]])},
        "x0": np.array([*TASK["x0"], TASK["setpoints"][0]]),
        "model": "cstr",
        "normalise_a": True,
        "normalise_o": True,
        "noise": noise,
        "noise_percentage": 0.001,
        "integration_method": "casadi",
        "custom_reward": pcgym_reward,
    }


def pcgym_episode(model) -> float:
    """``J`` of an SB3 policy on pc-gym's env (no noise), deterministic."""
    from pcgym import make_env

    env = make_env(pcgym_params(noise=False))
    obs, _ = env.reset()
    ca, tc = [], []
    for _ in range(STEPS):
        action, _ = model.predict(obs, deterministic=True)
        obs, _, _, _, _ = env.step(action)
        ca.append(float(env.state[0]))
        tc.append(TC_BOX[0] + (float(np.ravel(action)[0]) + 1) * (TC_BOX[1] - TC_BOX[0]) / 2)
    return task_cost(ca, np.clip(tc, *TC_BOX))


def run_sb3(algo: str, seed: int, budget: float, steps: int, every: int) -> dict:
    import stable_baselines3 as sb3
    import torch
    from pcgym import make_env
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.logger import Logger

    torch.set_num_threads(1)
    lr = {"SAC": 0.01, "DDPG": 0.001}.get(algo, 3e-4)
    model = getattr(sb3, algo)(
        "MlpPolicy", make_env(pcgym_params(noise=True)), learning_rate=lr, seed=seed,
        verbose=0, device="cpu",
    )  # fmt: skip
    model.set_logger(Logger(folder=None, output_formats=[]))

    class Score(BaseCallback):
        def __init__(self):
            super().__init__()
            self.t0, self.scoring, self.curve = time.perf_counter(), 0.0, []

        def _on_step(self) -> bool:
            wall = time.perf_counter() - self.t0 - self.scoring
            if self.num_timesteps % every == 0:
                start = time.perf_counter()
                self.curve.append((self.num_timesteps, wall, pcgym_episode(self.model)))
                self.scoring += time.perf_counter() - start
            return wall < budget

    score = Score()
    model.learn(total_timesteps=steps, callback=score)
    return {"curve": score.curve}


def _job(job):
    name, fn, args = job
    return name, args, {"ours": run_ours, "sb3": run_sb3}[fn](*args)


def reached(curve, target: float):
    """``(wall s, steps)`` of the first point of ``curve`` at or below ``target``, or None."""
    return next(((w, s) for s, w, c in curve if c <= target), None)


#: The oracles' names in the tables.
ORACLES = {"nmpc": "NMPC, true model, N = 17", "pcgym": "pc-gym's oracle (do-mpc, IPOPT)"}


def _med(xs):
    return statistics.median(xs) if xs else float("nan")


def _at(points) -> str:
    """Median wall s and plant steps of the ``(wall s, steps)`` points, or ``-``."""
    if not points:
        return "-"
    return f"{_med([w for w, _ in points]):.1f}, {_med([s for _, s in points]):,.0f}"


def tables(ref: dict, runs: dict) -> dict:
    """The page's tables from the oracle's ``ref`` and the learners' ``runs``."""
    j_star = ref["nmpc"]["cost"]
    rows, seeds = [], []
    for name, rs in runs.items():
        ok = [r["reached"] for r in rs if r["reached"]]
        ok30 = [r["reached_loose"] for r in rs if r["reached_loose"]]
        fin = _med([r["final_cost"] for r in rs])
        ids = ", ".join(str(r["seed"]) for r in rs)
        label = f"{name}, seed{'s' if len(rs) > 1 else ''} {ids}"
        rows.append([
            label, f"{len(ok)}/{len(rs)}", _at(ok), f"{len(ok30)}/{len(rs)}", _at(ok30),
            f"{fin:.4g}", f"{fin / j_star - 1:+.1%}",
            f"{_med([r['best_cost'] for r in rs]):.4g}",
            f"{_med([r['total_steps'] for r in rs]):,.0f}, "
            f"{_med([r['total_wall_s'] for r in rs]):,.0f}",
        ])  # fmt: skip
        seeds += [[name, r["seed"], f"{r['final_cost']:.4g}", f"{r['best_cost']:.4g}",
                   _at([r["reached_loose"]] if r["reached_loose"] else []),
                   r.get("solved", "-")] for r in rs]  # fmt: skip
    rows += [[f"oracle: {ORACLES.get(name, name)}", "-", "-", "-", "-", f"{r['cost']:.4g}",
              f"{r['cost'] / j_star - 1:+.1%}", "-", "-"] for name, r in ref.items()]  # fmt: skip
    ours = {n: rs for n, rs in runs.items() if n.startswith("torchrl-pc")}
    sb3 = {n: rs for n, rs in runs.items() if n.startswith("SB3")}
    targets = []
    for name, rs in ours.items():
        hits = [r["reached"][0] for r in rs if r["reached"]]
        sb3_hits = [_med([r["reached"][0] for r in v if r["reached"]]) for v in sb3.values()
                    if any(r["reached"] for r in v)]  # fmt: skip
        if hits and sb3_hits:
            ratio = min(sb3_hits) / _med(hits)
            targets.append([f"`{name}`: >= 50x less wall time to within 10 % of the oracle",
                            f"{ratio:.1f}x", "met" if ratio >= 50 else "not met"])  # fmt: skip
        else:
            n_sb3 = sum(len(v) for v in sb3.values())
            nor = "" if sb3_hits else ", nor of SB3's"
            got = (f"{len(hits)} of its {len(rs)} runs came within 10 % (median "
                   f"{_med(hits):.1f} s), none of SB3's {n_sb3}" if hits else
                   f"no run of it came within 10 %{nor}")  # fmt: skip
            targets.append([f"`{name}`: >= 50x less wall time to within 10 % of the oracle",
                            got, "not met"])  # fmt: skip
        loose = [r["reached_loose"][0] for r in rs if r["reached_loose"]]
        sb3_loose = [_med([r["reached_loose"][0] for r in v if r["reached_loose"]])
                     for v in sb3.values() if any(r["reached_loose"] for r in v)]  # fmt: skip
        if loose and sb3_loose:  # the looser level, where the 10 % one has no value
            ratio = min(sb3_loose) / _med(loose)
            targets.append([f"`{name}`: less wall time to within 30 % (no target; 50x at 10 %)",
                            f"{ratio:.1f}x", "-"])  # fmt: skip
        gap = _med([r["final_cost"] for r in rs]) / j_star - 1
        best_sb3 = min((_med([r["final_cost"] for r in v]) / j_star - 1 for v in sb3.values()),
                       default=None)  # fmt: skip
        if best_sb3 is not None:
            targets.append([f"`{name}`: a smaller final gap than SB3's",
                            f"{gap:+.1%} against {best_sb3:+.1%}",
                            "met" if gap < best_sb3 else "not met"])  # fmt: skip
    return {
        "runs": {
            "columns": ["run", "reached J <= 1.1 J*", "wall s, plant steps to it (median)",
                        "reached J <= 1.3 J*", "wall s, plant steps to it (median)",
                        "final J (median)", "final gap", "best J seen (median)",
                        "plant steps, wall s in all (median)"],
            "rows": rows,
            "notes": [f"J* = {j_star:.4g}: the NMPC oracle on the true model, N = 17. One CPU "
                      "thread per run, the scoring's own time left out of every wall time."],
        },
        "seeds": {
            "columns": ["run", "seed", "final J", "best J seen", "wall s, plant steps to "
                        "within 30 %", "solved its own criterion"],
            "rows": seeds,
        },
        "targets": {"columns": ["target", "measured", ""], "rows": targets},
    }  # fmt: skip


def render_recorded(source: Path, results: Path) -> None:
    """Write ``results`` from the recorded run ``source`` (nothing is run)."""
    old = json.loads(source.read_text())
    data = old.get("data") or {"oracle": old["oracle"], "runs": old["runs"]}
    t = tables(data["oracle"], data["runs"])
    write_results(results, "compare_pcgym_task.py", t, data=data,
                  recorded=old.get("provenance") or old)  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0])
    parser.add_argument("--budget", type=float, default=300.0, help="wall seconds per run")
    parser.add_argument(
        "--sb3-seeds",
        type=int,
        nargs="+",
        default=None,
        help="SB3's seeds (default --seeds; pc-gym's paper trains seed 1)",
    )
    parser.add_argument("--sb3-steps", type=int, default=50_000)
    parser.add_argument("--algos", nargs="*", default=["SAC", "DDPG"], help="none: no SB3 runs")
    parser.add_argument(
        "--overrides", nargs="*", default=[], help="more recipe overrides for this project's runs"
    )
    parser.add_argument("--eval-every", type=int, default=2000, help="SB3 steps per scoring")
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--nmpc-iter", type=int, default=10, help="L-BFGS-B iterations a step")
    parser.add_argument("--results", type=Path, help="write a results file (docs/results/)")
    parser.add_argument(
        "--from", dest="source", type=Path,
        help="render --results from this recorded run's JSON; run nothing",
    )  # fmt: skip
    args = parser.parse_args()
    if args.source is not None:
        if args.results is None:
            parser.error("--from needs --results (the file to write)")
        render_recorded(args.source, args.results)
        print(f"results: {args.results} (from {args.source})")
        return
    ref = oracle(args.nmpc_iter)
    j_star = ref["nmpc"]["cost"]
    for name, r in ref.items():
        print(f"oracle {name}: J = {r['cost']:.4g} ({r['eval_s']:.0f} s)", flush=True)
    ours = f"torchrl-pc ({' '.join(args.overrides) or 'recipe defaults'})"
    jobs = [(ours, "ours", (s, args.budget, tuple(args.overrides))) for s in args.seeds]
    have_sb3 = importlib.util.find_spec("stable_baselines3") and importlib.util.find_spec("pcgym")
    if args.algos and have_sb3:
        jobs += [(f"SB3 {a} on pc-gym", "sb3", (a, s, args.budget, args.sb3_steps,
                                                args.eval_every))
                 for a in args.algos for s in (args.sb3_seeds or args.seeds)]  # fmt: skip
    elif args.algos:
        print("Stable-Baselines3 or pc-gym is not installed: their rows are left out")
    runs: dict[str, list[dict]] = {}
    with mp.get_context("spawn").Pool(args.jobs) as pool:
        for name, a, r in pool.imap(_job, jobs):
            hit = reached(r["curve"], THRESHOLD * j_star)
            loose = reached(r["curve"], LOOSE * j_star)
            r.update(
                reached_loose=loose,
                seed=a[1] if name.startswith("SB3") else a[0],
                reached=hit,
                final_cost=r.get("deployed_cost", r["curve"][-1][2] if r["curve"] else np.nan),
                best_cost=min((c for _, _, c in r["curve"]), default=float("nan")),
                total_steps=r["curve"][-1][0] if r["curve"] else 0,
                total_wall_s=r["curve"][-1][1] if r["curve"] else 0.0,
            )
            runs.setdefault(name, []).append(r)
            where = f"{hit[0]:.1f} s, {hit[1]} steps" if hit else "not reached"
            where30 = f"{loose[0]:.1f} s, {loose[1]} steps" if loose else "not reached"
            print(f"{name} seed {r['seed']}: within 10 % of the oracle: {where}; within 30 %: "
                  f"{where30}; final J "
                  f"{r['final_cost']:.4g} (gap {r['final_cost'] / j_star - 1:+.1%}), best "
                  f"{r['best_cost']:.4g}", flush=True)  # fmt: skip

    print(f"\noracle J = {j_star:.4g} (NMPC, true model, N=17); one thread per run, "
          f"{args.budget:.0f} s budget, seeds {args.seeds} (SB3: "
          f"{args.sb3_seeds or args.seeds})")  # fmt: skip
    t = tables(ref, runs)
    for table in t.values():
        print("\n| " + " | ".join(table["columns"]) + " |\n" + "|---" * len(table["columns"]) + "|")
        for row in table["rows"]:
            print("| " + " | ".join(str(c) for c in row) + " |")
    if args.results:
        write_results(args.results, "compare_pcgym_task.py", t, data={"oracle": ref, "runs": runs})
        print(f"results: {args.results}")


if __name__ == "__main__":
    main()
