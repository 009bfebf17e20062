"""Env steps per second: this project's env against pc-gym's and a bare torch loop.

Run:  python benchmarks/compare_pcgym.py [--batches 1 64 4096 65536] [--steps 200]
      [--pcgym-steps 2000] [--results docs/results/compare_pcgym.json]

In one process, with random actions and episode resets included everywhere:

- pc-gym (`pip install pcgym`; the script says so and goes on without it): its
  `first_order_system` (the linear first-order ODE `dx/dt = (K u - x) / tau`, pc-gym's
  LTI model) and its `cstr`, each one gymnasium env integrated by CasADi (pc-gym's
  default) and by JAX (the other method it offers), 100-step episodes;
- this project, on the same first-order plant (`K = 1`, `tau = 0.5`, `dt = 0.1`, exact
  zero-order-hold discretisation): the gymnasium adapter (one plant, numpy in and out)
  and the batched `ProcessControlEnv` through `step_and_maybe_reset` at every batch
  size, which is how TorchRL's collectors step it;
- this project's nonlinear `cstr` (the same balances, parameters and sample time as
  pc-gym's `cstr`; fixed-step RK4 at the fewest substeps its step-halving check passes,
  3 a sample) through `step_and_maybe_reset` at every batch size, the same compiled
  (`compile=True`) at 64 and 4,096 plants and with 10 substeps (the count before
  `substeps="auto"`) at 4,096, against pc-gym's `cstr` (CasADi);
- a bare torch loop doing the same arithmetic with resets (the paper machine, as
  `benchmarks/env_throughput.py`), beside `step_and_maybe_reset` on the paper machine.

Prints plant-steps/s and the ratios. Targets: batched env >= 10,000x pc-gym's single-env
steps/s; the nonlinear cstr at 4,096 plants >= 1,000x pc-gym's `cstr` per plant-step;
`step_and_maybe_reset` <= 1.5x the bare loop with resets at 4,096 plants.
"""

from __future__ import annotations

import argparse
import importlib.metadata
import importlib.util
import sys
import time
from pathlib import Path

import control
import numpy as np
import torch

from torchrl_pc.envs import ProcessControlEnv, ProcessControlGymEnv
from torchrl_pc.plants import LTIPlant, cstr, paper_machine

sys.path.insert(0, str(Path(__file__).resolve().parent))
from env_throughput import bare_loop, step_and_reset_time  # noqa: E402  (one timing loop)
from provenance import write_results  # noqa: E402  (benchmarks/provenance.py)

K, TAU, DT, EPISODE = 1.0, 0.5, 0.1, 100


def first_order_plant() -> LTIPlant:
    """pc-gym's first_order_system, discretised exactly at its sample time."""
    return LTIPlant.from_control(
        control.tf([K], [TAU, 1.0]),
        dt=DT,
        u_bounds=(0.0, 1.0),
        y_bounds=(0.0, 1.0),
        name="first_order_system",
    )


def pcgym_rate(model: str, method: str, steps: int) -> float:
    """Steps/s of one pc-gym env with random actions, resetting every episode."""
    from pcgym import make_env

    rng = np.random.default_rng(0)
    if model == "first_order_system":
        params = {
            "model": "first_order_system",
            "SP": {"x": [0.5] * EPISODE},
            "o_space": {"low": np.array([0.0, 0.0]), "high": np.array([1.0, 1.0])},
            "a_space": {"low": np.array([0.0]), "high": np.array([1.0])},
            "x0": np.array([0.1, 0.5]),
        }
    else:  # pc-gym's CSTR example: coolant temperature -> concentration
        params = {
            "model": "cstr",
            "SP": {"Ca": [0.85] * EPISODE},
            "o_space": {"low": np.array([0.7, 300, 0.8]), "high": np.array([1, 350, 0.9])},
            "a_space": {"low": np.array([295.0]), "high": np.array([302.0])},
            "x0": np.array([0.8, 330, 0.8]),
        }
    params.update(N=EPISODE, tsim=EPISODE * DT, integration_method=method)
    env = make_env(params)
    env.reset()
    for _ in range(5):  # warm-up (JAX compiles its step)
        env.step(rng.uniform(-1, 1, 1))
    env.reset()
    start = time.perf_counter()
    for _ in range(steps):
        _, _, done, trunc, _ = env.step(rng.uniform(-1, 1, 1))
        if done or trunc:
            env.reset()
    return steps / (time.perf_counter() - start)


def gym_adapter_rate(plant: LTIPlant, steps: int) -> float:
    env = ProcessControlGymEnv(plant, max_steps=EPISODE)
    rng = np.random.default_rng(0)
    env.reset(seed=0)
    start = time.perf_counter()
    for _ in range(steps):
        _, _, term, trunc, _ = env.step(rng.uniform(0, 1, (1,)).astype(np.float32))
        if term or trunc:
            env.reset()
    return steps / (time.perf_counter() - start)


def batched_time(plant: LTIPlant, n: int, steps: int, u: torch.Tensor, max_steps: int) -> float:
    """Seconds for ``steps`` calls of ``step_and_maybe_reset`` on ``n`` plants."""
    env = ProcessControlEnv(plant, batch_size=[n], seed=0, settle_steps=5, max_steps=max_steps)
    return step_and_reset_time(env, u, steps)


METHODS = {"casadi": "CasADi", "jax": "JAX"}


def _rate_rows(rates: dict[str, float], ref_key: str) -> list[list[str]]:
    """``rates`` as table rows, each against ``ref_key``'s rate where it was measured."""
    ref = rates.get(ref_key)
    return [[name, f"{r:.3g}", f"{r / ref:.3g}" if ref else "-"] for name, r in rates.items()]


def _print(columns: list[str], rows: list[list[str]]) -> None:
    print("\n| " + " | ".join(columns) + " |\n|" + "---|" * len(columns))
    for row in rows:
        print("| " + " | ".join(row) + " |")


def _plants(n: int) -> str:
    return "1 plant" if n == 1 else f"{n:,} plants"


def _verdict(met: bool, what: str) -> str:
    return f"target {what}: {'met' if met else '**not met**'}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--batches", type=int, nargs="+", default=[1, 64, 4096, 65536])
    parser.add_argument("--steps", type=int, default=200, help="batched steps per timing")
    parser.add_argument("--pcgym-steps", type=int, default=2000)
    parser.add_argument("--repeats", type=int, default=3, help="best of this many timings")
    parser.add_argument("--results", type=Path, help="write a results file (docs/results/)")
    args = parser.parse_args()
    torch.manual_seed(0)
    threads = torch.get_num_threads()
    print(f"torch {torch.__version__}, threads {threads}")
    have_pcgym = importlib.util.find_spec("pcgym") is not None
    pcgym: dict[tuple[str, str], float] = {}
    if have_pcgym:
        for model in ("first_order_system", "cstr"):
            for method in METHODS:
                try:
                    pcgym[model, method] = max(  # best of the repeats, as ours
                        pcgym_rate(model, method, args.pcgym_steps) for _ in range(args.repeats)
                    )
                except Exception as err:  # one integrator failing leaves the others
                    print(f"pc-gym {model} ({method}) failed: {type(err).__name__}: {err}")
    else:
        print("pc-gym is not installed (pip install pcgym): its rows are left out")
    name = lambda model, method: f"pc-gym `{model}` ({METHODS[method]})"  # noqa: E731
    rates = {name(*k): v for k, v in pcgym.items()}
    plant = first_order_plant()
    rates["torchrl-pc gymnasium adapter (1 plant)"] = max(
        gym_adapter_rate(plant, args.pcgym_steps) for _ in range(args.repeats)
    )
    for n in args.batches:
        steps = args.steps if n < 65536 else max(args.steps // 4, 20)
        u = torch.rand(n, 1)
        t = min(batched_time(plant, n, steps, u, EPISODE) for _ in range(args.repeats))
        rates[f"torchrl-pc `step_and_maybe_reset`, {_plants(n)}"] = n * steps / t
    linear_ref = name("first_order_system", "casadi")
    linear = _rate_rows(rates, linear_ref)
    linear_cols = ["env (first-order plant unless named)", "steps/s", "x pc-gym (CasADi)"]
    _print(linear_cols, linear)

    nonlinear_rates = {k: v for k, v in rates.items() if k.startswith("pc-gym `cstr`")}
    reactor = cstr()  # RK4 at the fewest substeps its step-halving check passes
    k = reactor.substeps
    kinds = [(reactor, f"RK4, {k} substeps", args.batches)]
    kinds.append((reactor.replace(compile=True), f"RK4, {k} substeps, compiled",
                  [n for n in args.batches if n in (64, 4096)]))  # fmt: skip
    kinds.append((cstr(substeps=10), "RK4, 10 substeps", [n for n in args.batches if n == 4096]))
    for plant, label, batches in kinds:
        for n in batches:
            steps = max(args.steps // 4, 5) if n >= 4096 else args.steps
            u = reactor.u_bounds.low + torch.rand(n, 1) * reactor.u_bounds.range
            t = min(batched_time(plant, n, steps, u.float(), EPISODE) for _ in range(args.repeats))
            nonlinear_rates[f"torchrl-pc `cstr` ({label}), {_plants(n)}"] = n * steps / t
    nonlinear_ref = name("cstr", "casadi")
    nonlinear = _rate_rows(nonlinear_rates, nonlinear_ref)
    nonlinear_cols = ["nonlinear cstr env", "steps/s", "x pc-gym `cstr` (CasADi)"]
    _print(nonlinear_cols, nonlinear)

    pm = paper_machine()
    bare, ratios = [], {}
    for n in args.batches:
        steps = args.steps if n < 65536 else max(args.steps // 4, 20)
        u = torch.rand(n, 1) * 100.0
        tb = min(bare_loop(n, steps, u, resets=True) for _ in range(args.repeats))
        te = min(batched_time(pm, n, steps, u, 200) for _ in range(args.repeats))
        ratios[n] = te / tb
        bare.append([f"{n:,}", f"{n * steps / tb:.3g}", f"{n * steps / te:.3g}", f"{te / tb:.2f}x"])
    bare_cols = ["paper machine, N plants", "bare torch loop with resets, steps/s",
                 "`step_and_maybe_reset` steps/s", "ratio"]  # fmt: skip
    _print(bare_cols, bare)

    timing = f"torch threads {threads}, best of {args.repeats} timings"
    version = importlib.metadata.version("pcgym") if have_pcgym else None
    pcgym_note = f"pc-gym {version}" if version else "pc-gym not installed: its rows left out"
    linear_notes, nonlinear_notes, bare_notes = [timing, pcgym_note], [timing, pcgym_note], [timing]
    most = max(args.batches)
    if linear_ref in rates:
        best = rates[f"torchrl-pc `step_and_maybe_reset`, {_plants(most)}"] / rates[linear_ref]
        linear_notes.append(_verdict(best >= 10_000, f"batched env >= 10,000x pc-gym's "
                                     f"steps/s ({best:,.0f}x at {most:,} plants)"))  # fmt: skip
    for label in (f"RK4, {k} substeps", f"RK4, {k} substeps, compiled"):
        at = f"torchrl-pc `cstr` ({label}), 4,096 plants"
        if nonlinear_ref in nonlinear_rates and at in nonlinear_rates:
            x = nonlinear_rates[at] / nonlinear_rates[nonlinear_ref]
            what = f"the nonlinear cstr ({label}) at 4,096 plants >= 1,000x pc-gym's `cstr`"
            nonlinear_notes.append(_verdict(x >= 1_000, f"{what} ({x:,.0f}x)"))
    if 4096 in ratios:
        bare_notes.append(_verdict(ratios[4096] <= 1.5, f"`step_and_maybe_reset` <= 1.5x the "
                                   f"bare loop at 4,096 plants ({ratios[4096]:.2f}x)"))  # fmt: skip
    for note in linear_notes[2:] + nonlinear_notes[2:] + bare_notes[1:]:
        print(note)
    if args.results is not None:
        tables = {
            "nonlinear": {"columns": nonlinear_cols, "rows": nonlinear, "notes": nonlinear_notes},
            "linear": {"columns": linear_cols, "rows": linear, "notes": linear_notes},
            "bare": {"columns": bare_cols, "rows": bare, "notes": bare_notes},
        }
        data = {"pcgym": {f"{m} ({k})": v for (m, k), v in pcgym.items()}, "ratios": ratios}
        measures = ["torchrl_pc", "benchmarks/compare_pcgym.py", "benchmarks/env_throughput.py"]
        write_results(args.results, "compare_pcgym.py", tables, data=data, measures=measures)
        print(f"results: {args.results}")


if __name__ == "__main__":
    main()
