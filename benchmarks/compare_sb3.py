"""Time to solved: this project's DDPG against Stable-Baselines3 TD3 and DDPG.

Run:  python benchmarks/compare_sb3.py [--seeds 0 1 2] [--budget 300] [--noise 0.1]
      [--algos TD3 DDPG] [--jobs 2] [--stability 5] [--results docs/results/compare_sb3.json]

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
algorithm; ``--results`` writes them to a results file for the docs page
(``tools/results_pages.py``). Targets: the defaults >= 50x faster than the faster SB3
algorithm; `sample_efficient` <= 3,000 plant steps median, fewer than SB3.
"""

from __future__ import annotations

import argparse
import importlib.util
import multiprocessing as mp
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from provenance import write_results  # noqa: E402  (benchmarks/provenance.py)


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


RUN_COLUMNS = ["run", "seed", "solved", "wall s", "plant steps", "stability", "final IAE"]
SUMMARY_COLUMNS = ["run", "solved", "median wall s to solved", "median plant steps to solved",
                   "stability", "final IAE", "faster than the faster SB3"]  # fmt: skip


def _median(xs):
    return statistics.median(xs) if xs else float("nan")


def _sb3_medians(rows: dict, key: str) -> dict[str, float]:
    """Each SB3 run name that solved a seed: the median of ``key`` over its solved seeds."""
    return {
        name: _median([r[key] for r in rs if r["solved"]])
        for name, rs in rows.items()
        if name.startswith("SB3") and any(r["solved"] for r in rs)
    }


def _faster_sb3(rows: dict) -> str | None:
    """The SB3 run name with the smallest median wall time to solved (None: none solved)."""
    walls = _sb3_medians(rows, "wall_s")
    return min(walls, key=walls.get) if walls else None


def summarize(rows: dict) -> tuple[list[list], str | None]:
    """One summary row per run name (medians over its solved seeds, the seeds' own values
    in brackets) and the name of the faster SB3 run."""
    best = _faster_sb3(rows)
    best_wall = _median([r["wall_s"] for r in rows[best] if r["solved"]]) if best else None
    out = []
    for name, rs in rows.items():
        ok = [r for r in rs if r["solved"]]
        walls = [r["wall_s"] for r in ok]
        steps = [r["steps"] for r in ok]
        stabs = [r["stability"] for r in ok if r["stability"] is not None]
        missed = [str(r["seed"]) for r in rs if not r["solved"]]
        each = ", ".join(f"{w:.1f}" for w in walls)
        if missed:
            each += ("; " if each else "") + f"seed {', '.join(missed)} not solved"
        ratio = f"{best_wall / _median(walls):.1f}x" if ok and best_wall else "-"
        out.append([
            name, f"{len(ok)}/{len(rs)}", f"{_median(walls):.1f} ({each})" if ok else "-",
            f"{_median(steps):,.0f} ({', '.join(f'{s:,}' for s in steps)})" if ok else "-",
            f"{_median(stabs):.2f}" if stabs else "-", f"{_median([r['iae'] for r in rs]):.3g}",
            ratio,
        ])  # fmt: skip
    return out, best


def targets(rows: dict, best: str | None) -> list[list[str]]:
    """The benchmark's targets (module docstring) against the runs."""
    out = []
    fast = [r for r in rows.get("torchrl-pc fast", []) if r["solved"]]
    target = "defaults (`fast`) >= 50x faster to solved than the faster SB3"
    if fast and best:
        best_wall = _median([r["wall_s"] for r in rows[best] if r["solved"]])
        ratio = best_wall / _median([r["wall_s"] for r in fast])
        out.append([target, f"{ratio:.1f}x", "met" if ratio >= 50 else "not met"])
    elif fast and any(n.startswith("SB3") for n in rows):
        out.append([target, "SB3 solved no seed within the budget", "not measured"])
    eff = [r["steps"] for r in rows.get("torchrl-pc sample_efficient", []) if r["solved"]]
    if eff:
        med = _median(eff)
        sb3 = min(_sb3_medians(rows, "steps").values(), default=None)
        ok = med <= 3000 and (sb3 is None or med < sb3)
        fewer = "" if sb3 is None else f" (SB3's fewest: {sb3:,.0f})"
        out.append(["`sample_efficient` <= 3,000 median plant steps, fewer than SB3",
                    f"{med:,.0f}{fewer}", "met" if ok else "not met"])  # fmt: skip
    return out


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
    parser.add_argument("--results", type=Path, help="write a results file (docs/results/)")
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
    runs = []
    with mp.get_context("spawn").Pool(args.jobs) as pool:
        for name, a, r in pool.imap(_job, jobs):
            rows.setdefault(name, []).append({"seed": a[1], **r})
            runs.append([name, a[1], r["solved"], f"{r['wall_s']:.1f}", r["steps"],
                         "-" if r["stability"] is None else f"{r['stability']:.2f}",
                         f"{r['iae']:.3g}"])  # fmt: skip
            stab = "-" if r["stability"] is None else f"{r['stability']:.2f}"
            print(
                f"{name:<28} seed {a[1]}: solved {r['solved']}, {r['wall_s']:.1f} s, "
                f"{r['steps']} steps, stability {stab}, IAE {r['iae']:.3g}",
                flush=True,
            )

    summary, best = summarize(rows)
    print(f"\none thread per run, {args.budget:.0f} s budget, seeds {args.seeds}\n")
    print("| " + " | ".join(SUMMARY_COLUMNS) + " |\n" + "|---" * len(SUMMARY_COLUMNS) + "|")
    for row in summary:
        print("| " + " | ".join(str(c) for c in row) + " |")
    if args.results is not None:
        tables = {
            "runs": {"columns": RUN_COLUMNS, "rows": runs},
            "summary": {
                "columns": SUMMARY_COLUMNS,
                "rows": summary,
                "notes": [
                    f"One torch thread per run, {args.budget:.0f} s wall budget per run, "
                    f"seeds {', '.join(map(str, args.seeds))}; in brackets the seeds' own "
                    f"values; the last column: the median wall time of the faster SB3 "
                    f"algorithm ({best or 'none solved'}) over the run's."
                ],
            },
            "targets": {"columns": ["target", "measured", ""], "rows": targets(rows, best)},
        }
        write_results(args.results, "compare_sb3.py", tables, data=rows)
        print(f"results: {args.results}")


if __name__ == "__main__":
    main()
