"""Step cost of a plant-family env against the single-model env, side by side.

Run:  python benchmarks/family_step.py [--batches 64 4096] [--steps 300]

Both envs step ``fopdt`` (2 e^(-3s)/(10s+1), dt 1) with the same observation (the
family's longest dead time in the input history) through ``step_and_maybe_reset``, as
a collector does, episodes truncated at 200 steps (every plant of the family env is
drawn anew at its reset). The family: gain x[0.7, 1.4], time constants x[0.6, 1.6],
dead time -1 to +2 samples, the model-error issue's ranges. The target is a ratio
(family / single) of at most 1.5 at N = 4096.
"""

from __future__ import annotations

import argparse
import time

import torch

from torchrl_pc.envs import ProcessControlEnv
from torchrl_pc.plants import fopdt
from torchrl_pc.plants.family import PlantFamily


def time_steps(env: ProcessControlEnv, steps: int) -> float:
    """Seconds for ``steps`` calls of ``step_and_maybe_reset`` under a constant input."""
    td = env.reset()
    a = torch.full((env.n_envs, 1), 3.0)
    for _ in range(20):  # warm-up
        _, td = env.step_and_maybe_reset(td.set("action", a))
    start = time.perf_counter()
    for _ in range(steps):
        _, td = env.step_and_maybe_reset(td.set("action", a))
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--batches", type=int, nargs="+", default=[64, 4096])
    parser.add_argument("--steps", type=int, default=300)
    parser.add_argument("--repeats", type=int, default=5, help="best of this many timings")
    args = parser.parse_args()
    plant = fopdt()
    family = PlantFamily(plant, gain=(0.7, 1.4), time=(0.6, 1.6), delay=(-1, 2))
    print(f"torch {torch.__version__}, threads {torch.get_num_threads()}, {args.steps} steps")
    print(f"{'N':>6} | {'single us/step':>14} | {'family us/step':>14} | {'ratio':>6}")
    print("-" * 52)
    for n in args.batches:
        kw = {"batch_size": [n], "seed": 0, "history_u": max(family.max_delay)}
        single = ProcessControlEnv(plant, **kw)
        fam = ProcessControlEnv(plant, family=family, **kw)
        t1 = min(time_steps(single, args.steps) for _ in range(args.repeats))
        t2 = min(time_steps(fam, args.steps) for _ in range(args.repeats))
        us = lambda t: 1e6 * t / args.steps  # noqa: E731
        print(f"{n:>6} | {us(t1):>14.1f} | {us(t2):>14.1f} | {t2 / t1:>5.2f}x")


if __name__ == "__main__":
    main()
