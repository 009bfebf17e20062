"""How cost grows with the number of plants and with the plant's state dimension.

Run:  python benchmarks/scaling.py [--plants 1 4 16 64 256 1024 4096 16384 65536]
      [--states 1 2 4 8 16 32 64] [--train-plants 8 16 64 256 1024] [--train-states 1 2 4 8]
      [--max-wall 120] [--figure docs/figures/scaling.png] [--results docs/results/scaling.json]

Four measurements, each a table (and a panel of the figure):

1. env throughput (`step_and_maybe_reset`, plant-steps/s and ns per plant-step) against
   the number of plants, paper machine;
2. the same against the state dimension at 4,096 plants, random stable SISO plants
   (`control.drss`, seeded), each observed as `env.observation: auto` sizes it (the
   observation grows with the order);
3. one training run's wall time and frames to solved against the number of plants
   (recipe defaults, `collector.frames_per_batch = max(256, 4 N)` and the defaults'
   update-to-data ratio 1/8), paper machine, seed 0;
4. the training throughput (frames/s) and whether it solved within `--max-wall`,
   against the state dimension (random stable plants, their plant-scaled criterion).

``--results`` writes the four tables to a results file for the docs page
(``tools/results_pages.py``).
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
from pathlib import Path

import control
import numpy as np
import torch

from torchrl_pc.envs import ProcessControlEnv
from torchrl_pc.plants import LTIPlant, paper_machine
from torchrl_pc.training import compose_recipe, train
from torchrl_pc.training.builders import make_environment
from torchrl_pc.training.config import EnvConfig

sys.path.insert(0, str(Path(__file__).resolve().parent))
from env_throughput import step_and_reset_time  # noqa: E402  (one timing loop)
from provenance import write_results  # noqa: E402  (benchmarks/provenance.py)


def random_plant(n: int, seed: int = 0) -> LTIPlant:
    """A random stable SISO plant of order ``n``, DC gain scaled to 1, poles in |z| <= 0.9."""
    rng = np.random.default_rng(seed)
    while True:
        poles = []
        while len(poles) < n:
            r, th = rng.uniform(0.2, 0.9), rng.uniform(0, np.pi)
            if len(poles) <= n - 2 and rng.uniform() < 0.5:
                poles += [r * np.exp(1j * th), r * np.exp(-1j * th)]
            else:
                poles.append(rng.uniform(0.2, 0.9))
        den = np.real(np.poly(poles))
        num = rng.normal(size=n)
        if abs(num.sum()) > 0.1 * np.abs(num).sum():  # a DC gain well away from 0
            break
    g = control.tf(num, den, 1.0)
    g = g * (1.0 / float(control.dcgain(g)))
    return LTIPlant.from_control(g, u_bounds=(-2.0, 12.0), y_bounds=(0.0, 10.0),
                                 name=f"random_{n}")  # fmt: skip


def step_time(plant: LTIPlant, n: int, steps: int, repeats: int, **env_kwargs) -> float:
    """Best seconds per batched step of ``step_and_maybe_reset`` over ``repeats`` timings."""
    best = math.inf
    for _ in range(repeats):
        if env_kwargs:
            env = ProcessControlEnv(plant, batch_size=[n], seed=0, **env_kwargs)
        else:
            env = make_environment(plant, EnvConfig(), num_envs=n, seed=0)
        lo, hi = env.u_box.low, env.u_box.high
        u = lo + (hi - lo) * torch.rand(n, plant.n_u)
        best = min(best, step_and_reset_time(env, u, steps) / steps)
    return best


def train_run(overrides: list[str], max_wall: float, plant_cfg: dict | None = None) -> dict:
    cfg = compose_recipe("ddpg_siso", [
        "logger.backend=none", "seed=0", f"eval.max_wall_time_s={max_wall}", *overrides,
    ])  # fmt: skip
    if plant_cfg is not None:
        from omegaconf import OmegaConf

        cfg = OmegaConf.to_container(cfg, resolve=True)
        cfg["plant"] = plant_cfg
    with tempfile.TemporaryDirectory() as d:
        return train(cfg, d, progress=False)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--plants", type=int, nargs="+",
                   default=[1, 4, 16, 64, 256, 1024, 4096, 16384, 65536])  # fmt: skip
    p.add_argument("--states", type=int, nargs="+", default=[1, 2, 4, 8, 16, 32, 64])
    p.add_argument("--train-plants", type=int, nargs="+", default=[8, 16, 64, 256, 1024])
    p.add_argument("--train-states", type=int, nargs="+", default=[1, 2, 4, 8])
    p.add_argument("--steps", type=int, default=100)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--max-wall", type=float, default=120.0)
    p.add_argument("--figure", type=Path, default=None)
    p.add_argument("--results", type=Path, help="write a results file (docs/results/)")
    args = p.parse_args()
    torch.manual_seed(0)
    print(f"torch {torch.__version__}, threads {torch.get_num_threads()}")

    print("\n| plants | plant-steps/s | ns per plant-step |\n|---|---|---|")
    by_n = []
    for n in args.plants:
        t = step_time(paper_machine(), n, args.steps, args.repeats, settle_steps=5)
        by_n.append((n, n / t, 1e9 * t / n))
        print(f"| {n} | {n / t:.3g} | {1e9 * t / n:.3g} |")

    print("\n| states | observation width | plant-steps/s (4,096 plants) | ns per plant-step |"
          "\n|---|---|---|---|")  # fmt: skip
    by_x = []
    for k in args.states:
        plant = random_plant(k)
        width = make_environment(plant, EnvConfig(), num_envs=1).obs_dim
        t = step_time(plant, 4096, args.steps, args.repeats)
        by_x.append((k, 4096 / t, 1e9 * t / 4096, width))
        print(f"| {k} | {width} | {4096 / t:.3g} | {1e9 * t / 4096:.3g} |")

    print("\n| plants (training) | frames per batch | solved | wall s to solved | frames to solved "
          "| frames/s |\n|---|---|---|---|---|---|")  # fmt: skip
    by_train, fpbs = [], []
    for n in args.train_plants:
        fpb = max(256, 4 * n)
        fpbs.append(fpb)
        s = train_run([f"env.num_envs={n}", f"collector.frames_per_batch={fpb}",
                       f"collector.updates_per_batch={fpb // 8}",
                       f"eval.every_frames={max(1024, fpb)}"], args.max_wall)  # fmt: skip
        rate = s["total_frames"] / s["total_wall_time_s"]
        by_train.append((n, s["solved"], s["wall_time_s"], s["frames"], rate))
        print(
            f"| {n} | {fpb} | {s['solved']} | {s['wall_time_s']:.1f} | {s['frames']} | {rate:.3g} |"
        )

    print("\n| states (training) | solved | wall s | frames | frames/s |\n|---|---|---|---|---|")
    by_train_x = []
    for k in args.train_states:
        plant = random_plant(k)
        num, den = control.tfdata(plant_tf(plant))
        cfg = {"tf": {"num": [float(c) for c in num[0][0]], "den": [float(c) for c in den[0][0]],
                      "dt": 1.0}, "u_bounds": [-2.0, 12.0], "y_bounds": [0.0, 10.0]}  # fmt: skip
        s = train_run([], args.max_wall, plant_cfg=cfg)
        rate = s["total_frames"] / s["total_wall_time_s"]
        by_train_x.append((k, s["solved"], s["wall_time_s"], s["frames"], rate))
        print(f"| {k} | {s['solved']} | {s['wall_time_s']:.1f} | {s['frames']} | {rate:.3g} |")

    if args.results is not None:
        tables = {
            "plants": {
                "columns": ["plants", "plant-steps/s", "ns per plant-step"],
                "rows": [[f"{n:,}", f"{r:.2g}", f"{ns:,.3g}"] for n, r, ns in by_n],
                "notes": [f"`step_and_maybe_reset` on the paper machine, best of {args.repeats} "
                          f"x {args.steps} calls, {torch.get_num_threads()} threads."],
            },
            "states": {
                "columns": ["plant states (random stable SISO, 4,096 plants)",
                            "observation width (`observation: auto`)", "ns per plant-step"],
                "rows": [[k, width, f"{ns:,.3g}"] for k, _, ns, width in by_x],
            },
            "training": {
                "columns": ["plants (training, seed 0)", "frames per batch", "solved",
                            "wall s to solved", "frames to solved", "training frames/s"],
                "rows": [[f"{n:,}", f"{fpb:,}", ok, f"{w:.1f}", f"{f:,}", f"{rate:,.0f}"]
                         for (n, ok, w, f, rate), fpb in zip(by_train, fpbs, strict=True)],
                "notes": ["Updates per batch = frames per batch / 8 (the defaults' "
                          f"update-to-data ratio); at most {args.max_wall:.0f} s per run."],
            },
            "train_states": {
                "columns": ["plant states (training, seed 0)", "solved", "wall s", "frames",
                            "frames/s"],
                "rows": [[k, ok, f"{w:.1f}", f"{f:,}", f"{rate:,.0f}"]
                         for k, ok, w, f, rate in by_train_x],
                "notes": [f"Random stable plants, their plant-scaled criterion, at most "
                          f"{args.max_wall:.0f} s per run (wall s: to solved, or the run's "
                          "wall time when not solved)."],
            },
        }  # fmt: skip
        measures = ["torchrl_pc", "benchmarks/scaling.py", "benchmarks/env_throughput.py"]
        write_results(args.results, "scaling.py", tables, measures=measures)
        print(f"results: {args.results}")

    if args.figure:
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(1, 3, figsize=(15, 4))
        ax[0].loglog([r[0] for r in by_n], [r[1] for r in by_n], "o-", label="plant-steps/s")
        ax[0].loglog([r[0] for r in by_n], [r[0] * by_n[0][1] for r in by_n], "k:",
                     label="linear from 1 plant")  # fmt: skip
        ax[0].set_xlabel("plants in parallel [-]")
        ax[0].set_ylabel("plant-steps per second [1/s]")
        ax[0].set_title("env throughput, paper machine")
        ax[0].legend()
        ax[1].loglog([r[0] for r in by_x], [r[2] for r in by_x], "o-")
        ax[1].set_xlabel("plant states (random stable SISO, observation auto) [-]")
        ax[1].set_ylabel("time per plant-step, 4,096 plants [ns]")
        ax[1].set_title("env cost against the state dimension")
        ok = [r for r in by_train if r[1]]
        # two quantities on two y axes: each axis coloured as its line, both in one legend
        left = ax[2].semilogx([r[0] for r in ok], [r[2] for r in ok], "o-", color="C0",
                              label="wall time to solved (left axis)")  # fmt: skip
        ax2 = ax[2].twinx()
        right = ax2.semilogx([r[0] for r in ok], [r[3] for r in ok], "s--", color="C1",
                             label="frames to solved (right axis)")  # fmt: skip
        ax[2].set_xlabel("plants in parallel (training) [-]")
        ax[2].set_ylabel("wall time to solved [s]", color="C0")
        ax2.set_ylabel("frames to solved [-]", color="C1")
        ax[2].legend(handles=left + right, fontsize=8, loc="upper center",
                     bbox_to_anchor=(0.5, -0.2), ncols=2, frameon=False)  # fmt: skip
        ax[2].set_title("time to solved, paper machine, seed 0")
        fig.tight_layout()
        fig.savefig(args.figure, dpi=90)


def plant_tf(plant: LTIPlant):
    return control.ss2tf(control.ss(plant.A.numpy(), plant.B.numpy(), plant.C.numpy(),
                                    plant.D.numpy(), plant.dt))  # fmt: skip


if __name__ == "__main__":
    main()
