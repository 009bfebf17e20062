"""Time to solved: this project's DDPG against Stable-Baselines3 TD3 and DDPG.

Run:  python benchmarks/compare_sb3.py [--seeds 0 1 2] [--budget 300] [--noise 0.1]
      [--algos TD3 DDPG] [--jobs 2] [--stability 5]

Every run gets one CPU thread (`--jobs` runs at once, one per core) and the same wall
budget. SB3 (the `sb3` extra: `pip install -e ".[sb3]"`) trains on this project's
gymnasium registration of the paper machine (`torchrl_pc/PaperMachine-v0`: the same
plant, reward of eq (1), episode rules), with its defaults plus Gaussian action noise of
standard deviation `--noise` in SB3's scaled action space ([-1, 1]; 0.1 there is 5 % of
the input range). Every 1,000 steps a callback judges SB3's deterministic policy with
this project's own solved criterion (the 33 episodes of `evaluation/criterion.py`), the
evaluation time counted in the wall time as it is for this project's runs; a run stops
`--stability` evaluations after its first solve (the fraction of them still solved is
its stability) or at the budget. This project's rows: `recipes/ddpg_siso.py` defaults
(`fast`) and `preset=sample_efficient`, with the same thread, budget and stability rule.

Prints one row per run and a table: seeds solved, median wall time and plant steps to
solved, stability, final IAE, and the ratio of wall times against the faster SB3
algorithm. Targets: the defaults >= 50x faster than the faster SB3 algorithm;
`sample_efficient` <= 3,000 plant steps median, fewer than SB3.
"""

from __future__ import annotations

import argparse
import importlib.util
import multiprocessing as mp
import statistics
import tempfile
import time


def run_ours(preset: str, seed: int, budget: float, stability: int) -> dict:
    import torch

    from torchrl_pc.training import compose_recipe, train

    torch.set_num_threads(1)
    cfg = compose_recipe("ddpg_siso", [
        f"preset={preset}", f"seed={seed}", "logger.backend=none",
        f"eval.max_wall_time_s={budget}", f"eval.evals_after_solve={stability}",
    ])  # fmt: skip
    with tempfile.TemporaryDirectory() as d:
        s = train(cfg, d, progress=False)
    return {
        "solved": s["solved"],
        "wall_s": s["wall_time_s"],
        "steps": s["frames"],
        "stability": s["stability"],
        "iae": s["last_eval"]["mean_iae"] if s["last_eval"] else float("nan"),
    }


def run_sb3(algo: str, seed: int, budget: float, stability: int, noise: float) -> dict:
    import gymnasium as gym
    import numpy as np
    import stable_baselines3 as sb3
    import torch
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.logger import Logger
    from stable_baselines3.common.noise import NormalActionNoise

    import torchrl_pc  # noqa: F401  (registers the gymnasium ids)
    from torchrl_pc.evaluation.criterion import criterion_for
    from torchrl_pc.plants import paper_machine

    torch.set_num_threads(1)
    plant = paper_machine()
    criterion = criterion_for(plant)
    env = gym.make("torchrl_pc/PaperMachine-v0")
    model = getattr(sb3, algo)(
        "MlpPolicy", env, seed=seed, verbose=0, device="cpu",
        action_noise=NormalActionNoise(np.zeros(1), noise * np.ones(1)),
    )  # fmt: skip
    # No outputs: SB3 would make an SB3-<date> folder in the temp dir for every run.
    model.set_logger(Logger(folder=None, output_formats=[]))

    def policy(obs):
        action, _ = model.predict(obs.numpy().astype(np.float32), deterministic=True)
        return torch.as_tensor(action, dtype=torch.float32)

    class Judge(BaseCallback):
        def __init__(self):
            super().__init__()
            self.t0 = time.perf_counter()
            self.first = None  # (wall s, steps)
            self.after: list[bool] = []
            self.iae = float("nan")

        def _on_step(self) -> bool:
            if self.num_timesteps % 1000:
                return time.perf_counter() - self.t0 < budget
            result = criterion.evaluate(policy, plant)
            self.iae = result["summary"]["mean_iae"]
            if self.first is not None:
                self.after.append(bool(result["solved"]))
            elif result["solved"]:
                self.first = (time.perf_counter() - self.t0, self.num_timesteps)
            if self.first is not None and len(self.after) >= stability:
                return False
            return time.perf_counter() - self.t0 < budget

    judge = Judge()
    model.learn(total_timesteps=10_000_000, callback=judge)
    solved = judge.first is not None
    return {
        "solved": solved,
        "wall_s": judge.first[0] if solved else time.perf_counter() - judge.t0,
        "steps": judge.first[1] if solved else judge.num_timesteps,
        "stability": (sum(judge.after) / len(judge.after)) if judge.after else None,
        "iae": judge.iae,
    }


def _job(job):
    name, fn, args = job
    kind = {"ours": run_ours, "sb3": run_sb3}[fn]
    return name, args, kind(*args)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--budget", type=float, default=300.0, help="wall seconds per run")
    parser.add_argument("--noise", type=float, default=0.1, help="SB3 Gaussian noise std")
    parser.add_argument("--algos", nargs="+", default=["TD3", "DDPG"])
    parser.add_argument("--presets", nargs="+", default=["fast", "sample_efficient"])
    parser.add_argument("--stability", type=int, default=5)
    parser.add_argument("--jobs", type=int, default=2)
    args = parser.parse_args()
    jobs = [(f"torchrl-pc {p}", "ours", (p, s, args.budget, args.stability))
            for p in args.presets for s in args.seeds]  # fmt: skip
    jobs += [(f"SB3 {a} (noise {args.noise:g})", "sb3",
              (a, s, args.budget, args.stability, args.noise))
             for a in args.algos for s in args.seeds]  # fmt: skip
    if importlib.util.find_spec("stable_baselines3") is None:
        print("Stable-Baselines3 is not installed (pip install -e '.[sb3]'): its rows are left out")
        jobs = [j for j in jobs if j[1] != "sb3"]
    rows: dict[str, list[dict]] = {}
    with mp.get_context("spawn").Pool(args.jobs) as pool:
        for name, a, r in pool.imap(_job, jobs):
            rows.setdefault(name, []).append(r)
            stab = "-" if r["stability"] is None else f"{r['stability']:.2f}"
            print(
                f"{name:<28} seed {a[1]}: solved {r['solved']}, {r['wall_s']:.1f} s, "
                f"{r['steps']} steps, stability {stab}, IAE {r['iae']:.3g}",
                flush=True,
            )

    def med(xs):
        return statistics.median(xs) if xs else float("nan")

    sb3_best = min((med([r["wall_s"] for r in rs if r["solved"]]) for n, rs in rows.items()
                    if n.startswith("SB3") and any(r["solved"] for r in rs)),
                   default=float("nan"))  # fmt: skip
    print(f"\none thread per run, {args.budget:.0f} s budget, seeds {args.seeds}\n")
    print(
        "| run | solved | median wall s to solved | median plant steps to solved | "
        "stability | final IAE | faster than the faster SB3 |\n|---|---|---|---|---|---|---|"
    )
    for name, rs in rows.items():
        ok = [r for r in rs if r["solved"]]
        stabs = [r["stability"] for r in ok if r["stability"] is not None]
        w = med([r["wall_s"] for r in ok])
        ratio = f"{sb3_best / w:.1f}x" if ok and sb3_best == sb3_best else "-"
        print(
            f"| {name} | {len(ok)}/{len(rs)} | {w:.1f} | {med([r['steps'] for r in ok]):.0f} | "
            f"{med(stabs):.2f} | {med([r['iae'] for r in rs]):.3g} | {ratio} |"
        )


if __name__ == "__main__":
    main()
