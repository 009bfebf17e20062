"""Every catalogue plant learned with the recipe defaults, side by side with SIMC PI and MPC.

Run:  python benchmarks/catalogue.py [--plants fopdt sopdt ...] [--seeds 0 1 2]
      [--max-wall 600] [--frames 1500000] [--out runs/catalogue]
      [--results docs/results/catalogue.json]

For each plant and seed it trains ``recipes/ddpg_siso.py plant=<name>`` with the
recipe defaults (bounds are the only per-plant settings, and they live in the
catalogue), stopping at the plant-scaled criterion's first solve or the wall budget,
then runs the exported policy inside the run's trim (``eval.trim_gain=auto``: the
load-rejecting trim of :func:`torchrl_pc.agents.auto_trim`, the deployed controller),
SIMC PI, the MPC (with the plant's
model and horizon) and the estimator baselines tuned to each scenario's stated noise
(:mod:`torchrl_pc.evaluation.estimators`) through the nominal, output-noise and
load-disturbance scenarios. Prints one row per plant (median over seeds) with IAE
ratios against the MPC (nominal, noise) and SIMC PI (disturbances), as the targets of
the issue "Any plant" name them (solved within 10 minutes, nominal IAE <= 1.1x MPC,
disturbance IAE <= SIMC PI, output-noise IAE <= MPC on the SISO plants), and against
the best baseline of each scenario (the lowest IAE of every classical controller),
which is the comparison docs/benchmarks/catalogue.md states.

``--evaluate-only`` re-evaluates run directories already under ``--out`` (each
``<plant>_s<seed>``) without training.
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
from pathlib import Path

from torchrl_pc.baselines import MPCController
from torchrl_pc.baselines.operating_point import linear_pi
from torchrl_pc.evaluation.criterion import PAPER_PLANTS, mpc_horizon_for
from torchrl_pc.evaluation.estimators import estimator_baselines
from torchrl_pc.evaluation.report import deployed_controller
from torchrl_pc.evaluation.scenarios import run_scenario, scenarios_for
from torchrl_pc.plants import PLANTS
from torchrl_pc.run_record import RunRecord
from torchrl_pc.training import compose_recipe, train

sys.path.insert(0, str(Path(__file__).resolve().parent))
from provenance import write_results  # noqa: E402  (benchmarks/provenance.py)

DEFAULT_PLANTS = [p for p in PLANTS if p not in PAPER_PLANTS]


def scenario_names(n_y: int) -> list[str]:
    noise = "output_noise_0.1" if n_y == 1 else "mimo_output_noise"
    return ["nominal", noise, "disturbance_step_input", "disturbance_step_output"]


def evaluate(run_dir: Path) -> dict:
    """IAE of the exported policy, SIMC PI and MPC on each scenario."""
    record = RunRecord.read(run_dir)
    summary, plant = record.summary, record.plant
    horizon = 10 if plant.name in PAPER_PLANTS else mpc_horizon_for(plant)
    ctrls = {
        # The deployed controller: the policy inside the run's trim (auto: load-rejecting).
        "ddpg": deployed_controller(run_dir),
        "pi": linear_pi(plant),
        "mpc": MPCController(plant, horizon=horizon),
    }
    sc = scenarios_for(plant)
    out = {}
    for name in scenario_names(plant.n_y):
        tuned = estimator_baselines(plant, sc[name], horizon=horizon)
        for c, ctrl in {**ctrls, **tuned}.items():
            m = run_scenario(sc[name], ctrl, plant, **summary["eval_env"])["summary"]
            out[(name, c)] = m.get("mean_dist_iae", m["mean_iae"])
        best = min((c for c in (*ctrls, *tuned) if c != "ddpg"), key=lambda c: out[(name, c)])
        out[(name, "best")], out[(name, "best_name")] = out[(name, best)], best
    return {"summary": summary, "iae": out}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--plants", nargs="+", default=DEFAULT_PLANTS)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--max-wall", type=float, default=600.0)
    parser.add_argument(
        "--frames", type=int, default=1_500_000, help="frame budget (beyond 10 min of updates)"
    )
    parser.add_argument("--out", default="runs/catalogue")
    parser.add_argument("--set", nargs="*", default=[], help="extra hydra overrides")
    parser.add_argument(
        "--evaluate-only", action="store_true", help="re-evaluate the runs under --out"
    )
    parser.add_argument("--results", type=Path, help="write a results file (docs/results/)")
    args = parser.parse_args()
    taken = [
        d
        for name in args.plants
        for seed in args.seeds
        if (d := Path(args.out) / f"{name}_s{seed}" / "summary.json").exists()
    ]
    if taken and not args.evaluate_only:  # a run directory is never overwritten
        raise SystemExit(
            f"--out {args.out} holds runs already ({taken[0].parent}, ...): give a new --out, "
            "or --evaluate-only to re-evaluate them"
        )
    rows = []
    for name in args.plants:
        per_seed = []
        for seed in args.seeds:
            run_dir = Path(args.out) / f"{name}_s{seed}"
            overrides = [
                f"plant={name}",
                f"seed={seed}",
                "logger.backend=none",
                f"eval.max_wall_time_s={args.max_wall}",
                f"collector.total_frames={args.frames}",
                *args.set,
            ]
            cfg = compose_recipe("ddpg_siso", overrides)
            if not args.evaluate_only:
                train(cfg, run_dir, progress=False)
            per_seed.append(evaluate(run_dir))
        rows.append((name, per_seed))
        _print_row(name, per_seed)
    print()
    print(_table(rows))
    if args.results is not None:
        write_results(args.results, "catalogue.py", _tables(rows))
        print(f"results: {args.results}")


def _med(xs):
    xs = [x for x in xs if x is not None]
    return statistics.median(xs) if xs else float("nan")


def _solved_median(x: float) -> str:
    """A median over the solved seeds, ``-`` where none solved."""
    return "-" if math.isnan(x) else f"{x:.0f}"


def _row(name, per_seed) -> dict:
    s = [r["summary"] for r in per_seed]
    iae = [r["iae"] for r in per_seed]
    n_y = len(s[0]["plant"]["C"])
    nom, noise, d_in, d_out = scenario_names(n_y)
    return {
        "plant": name,
        "solved": f"{sum(x['solved'] for x in s)}/{len(s)}",
        "wall": _med([x["wall_time_s"] for x in s if x["solved"]]),
        "frames": _med([x["frames"] for x in s if x["solved"]]),
        "nominal": _med([i[(nom, "ddpg")] for i in iae]),
        "nominal_mpc": _med([i[(nom, "mpc")] for i in iae]),
        "noise": _med([i[(noise, "ddpg")] for i in iae]),
        "noise_mpc": _med([i[(noise, "mpc")] for i in iae]),
        "d_in": _med([i[(d_in, "ddpg")] for i in iae]),
        "d_in_pi": _med([i[(d_in, "pi")] for i in iae]),
        "d_out": _med([i[(d_out, "ddpg")] for i in iae]),
        "d_out_pi": _med([i[(d_out, "pi")] for i in iae]),
        **{
            f"{k}_best": _med([i[(sc, "best")] for i in iae])
            for k, sc in (("nominal", nom), ("noise", noise), ("d_in", d_in), ("d_out", d_out))
        },
        **{
            f"{k}_best_name": "/".join(sorted({i[(sc, "best_name")] for i in iae}))
            for k, sc in (("nominal", nom), ("noise", noise), ("d_in", d_in), ("d_out", d_out))
        },
    }


def _print_row(name, per_seed) -> None:
    r = _row(name, per_seed)
    print(json.dumps(r), flush=True)


def _tables(rows) -> dict:
    """The two tables of docs/benchmarks/catalogue.md: against the MPC and SIMC PI, and
    against the best baseline of each scenario."""
    plants, best = [], []
    for name, per_seed in rows:
        r = _row(name, per_seed)
        plants.append([
            name, r["solved"], _solved_median(r["wall"]), _solved_median(r["frames"]),
            f"{r['nominal']:.2f} ({r['nominal'] / r['nominal_mpc']:.2f}x)",
            f"{r['noise']:.2f} ({r['noise'] / r['noise_mpc']:.2f}x)",
            f"{r['d_in']:.2f} ({r['d_in'] / r['d_in_pi']:.2f}x)",
            f"{r['d_out']:.2f} ({r['d_out'] / r['d_out_pi']:.2f}x)",
        ])  # fmt: skip
        best.append([name] + [
            f"{r[k] / r[k + '_best']:.2f}x {r[k + '_best_name']} ({r[k + '_best']:.3g})"
            for k in ("nominal", "noise", "d_in", "d_out")
        ])  # fmt: skip
    return {
        "plants": {
            "columns": ["plant", "solved", "median s", "median frames", "nominal IAE (x MPC)",
                        "noise IAE (x MPC)", "input-load IAE (x SIMC PI)",
                        "output-load IAE (x SIMC PI)"],
            "rows": plants,
        },
        "best": {
            "columns": ["plant", "nominal", "output noise", "input load", "output load"],
            "rows": best,
            "notes": ["learned IAE / the best baseline's IAE, and which baseline that is"],
        },
    }  # fmt: skip


def _table(rows) -> str:
    t = _tables(rows)

    def md(table):
        out = ["| " + " | ".join(table["columns"]) + " |", "|---" * len(table["columns"]) + "|"]
        return out + ["| " + " | ".join(r) + " |" for r in table["rows"]]

    lines = md(t["plants"]) + ["", "Against the best baseline of each scenario (learned IAE / "
                               "best baseline's IAE, and which baseline that is):", ""]  # fmt: skip
    return "\n".join(lines + md(t["best"]))


if __name__ == "__main__":
    main()
