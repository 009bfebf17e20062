"""Plant-steps per second of ProcessControlEnv against a bare torch loop doing the same math.

Run:  python benchmarks/env_throughput.py [--steps 200] [--batches 1 64 4096 65536]
      [--results docs/results/env_throughput.json]

For each batch size N it times, in the same process:
- ``bare``: a plain torch loop with the env's per-step math (clip, state update,
  output, error, eq (1) reward, settle counter, termination, truncation,
  observation), no TensorDict;
- ``env.step``: ``ProcessControlEnv.step`` on a tensordict holding the action;
- ``rollout``: ``env.rollout(steps, policy, break_when_any_done=False)``, which
  also moves ``next`` to the root and resets finished sub-envs each step;
and, for the rollout, a bare loop that also restarts finished plants
(``bare+reset``). It prints plant-steps/s and the ratio of times (env / bare).
The target is ``env.step / bare <= 2`` at N = 4096.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import torch
from tensordict.nn import TensorDictModule

from torchrl_pc.envs import ProcessControlEnv
from torchrl_pc.plants import paper_machine

sys.path.insert(0, str(Path(__file__).resolve().parent))
from provenance import write_results  # noqa: E402  (benchmarks/provenance.py)


def bare_loop(n: int, steps: int, u: torch.Tensor, resets: bool = False) -> float:
    """The env's math in plain torch; with ``resets``, finished plants restart as in a rollout."""
    p = paper_machine()
    a_t, b_t, c_t = p.A.T, p.B.T, p.C.T
    lo, hi = p.u_bounds.low, p.u_bounds.high
    x = torch.full((n, 1), 5.0, dtype=torch.float64)
    y_set = torch.full((n, 1), 3.0, dtype=torch.float64)
    t = torch.zeros(n, 1, dtype=torch.int64)
    settle = torch.zeros(n, 1, dtype=torch.int64)
    u = u.to(torch.float64)
    start = time.perf_counter()
    for _ in range(steps):
        uc = torch.maximum(torch.minimum(u, hi), lo)
        x = torch.addmm(uc @ b_t, x, a_t)
        y = x @ c_t
        err = y - y_set
        abs_e = err.abs()
        band = (abs_e <= 0.01).all(-1, keepdim=True)  # the env's default epsilon
        reward = torch.where(band, 5.0, -abs_e.sum(-1, keepdim=True)).float()
        settle = (settle + 1) * band
        t = t + 1
        terminated = settle >= 5
        truncated = t >= 200
        done = terminated | truncated
        obs = torch.cat([y, y_set], -1).float()
        if resets:  # new initial output and setpoint where done, as the env's partial reset
            y0 = torch.rand(n, 1, dtype=torch.float64) * 10.0
            ys = torch.randint(0, 11, (n, 1)).to(torch.float64)
            x = torch.where(done, y0, x)
            y_set = torch.where(done, ys, y_set)
            settle = torch.where(done, 0, settle)
            t = torch.where(done, 0, t)
            obs = torch.cat([torch.where(done, y0, y), y_set], -1).float()
    del reward, obs
    return time.perf_counter() - start


def step_and_reset_time(env: ProcessControlEnv, u: torch.Tensor, steps: int) -> float:
    """Seconds for ``steps`` calls of ``step_and_maybe_reset`` with action ``u`` (after 3
    warm-up calls): how TorchRL's collectors step the env."""
    td = env.reset()
    for _ in range(3):
        _, td = env.step_and_maybe_reset(td.set("action", u))
    start = time.perf_counter()
    for _ in range(steps):
        _, td = env.step_and_maybe_reset(td.set("action", u))
    return time.perf_counter() - start


def env_step(n: int, steps: int, u: torch.Tensor) -> float:
    env = ProcessControlEnv(paper_machine(), batch_size=[n], seed=0, settle_steps=5)
    td = env.reset()
    td.set("action", u)
    start = time.perf_counter()
    for _ in range(steps):
        env.step(td)
    return time.perf_counter() - start


def env_rollout(n: int, steps: int, u: torch.Tensor) -> float:
    env = ProcessControlEnv(paper_machine(), batch_size=[n], seed=0, settle_steps=5)
    policy = TensorDictModule(lambda obs: u, in_keys=["observation"], out_keys=["action"])
    env.rollout(2, policy, break_when_any_done=False)
    start = time.perf_counter()
    env.rollout(steps, policy, break_when_any_done=False)
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=200)
    parser.add_argument("--batches", type=int, nargs="+", default=[1, 64, 4096, 65536])
    parser.add_argument("--repeats", type=int, default=3, help="best of this many timings")
    parser.add_argument("--results", type=Path, help="write a results file (docs/results/)")
    args = parser.parse_args()
    torch.manual_seed(0)
    print(f"torch {torch.__version__}, threads {torch.get_num_threads()}, {args.steps} steps")
    print(
        f"{'N':>7} | {'bare steps/s':>13} | {'env.step steps/s':>16} | {'ratio':>6} | "
        f"{'bare+reset /s':>15} | {'rollout steps/s':>15} | {'ratio':>6}"
    )
    print("-" * 98)
    rows = []
    for n in args.batches:
        u = torch.rand(n, 1) * 100.0
        steps = args.steps if n < 65536 else max(args.steps // 4, 20)
        tb = min(bare_loop(n, steps, u) for _ in range(args.repeats))
        ts = min(env_step(n, steps, u) for _ in range(args.repeats))
        tbr = min(bare_loop(n, steps, u, resets=True) for _ in range(args.repeats))
        tr = min(env_rollout(n, steps, u) for _ in range(args.repeats))
        rate = lambda t, n=n, steps=steps: n * steps / t  # noqa: E731
        print(
            f"{n:>7} | {rate(tb):>13.3e} | {rate(ts):>16.3e} | {ts / tb:>5.2f}x | "
            f"{rate(tbr):>15.3e} | {rate(tr):>15.3e} | {tr / tbr:>5.2f}x"
        )
        rows.append([n, f"{rate(tb):.3e}", f"{rate(ts):.3e}", f"{ts / tb:.2f}x",
                     f"{rate(tbr):.3e}", f"{rate(tr):.3e}", f"{tr / tbr:.2f}x"])  # fmt: skip
    if args.results is not None:
        head = ["N", "bare steps/s", "env.step steps/s", "ratio", "bare+reset steps/s",
                "rollout steps/s", "ratio"]  # fmt: skip
        threads = torch.get_num_threads()
        note = f"torch threads {threads}, {args.steps} steps, best of {args.repeats}"
        tables = {"throughput": {"columns": head, "rows": rows, "notes": [note]}}
        write_results(args.results, "env_throughput.py", tables)
        print(f"results: {args.results}")


if __name__ == "__main__":
    main()
