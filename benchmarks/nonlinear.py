"""A nonlinear plant learned with the recipe defaults, beside the controllers an engineer
would deploy (SIMC PI and MPC + Kalman filter designed on the linearisation at the
operating point) and the NMPC oracle with the true model, on the same wide-range episodes.

Run:  python benchmarks/nonlinear.py [--plant cstr] [--seeds 0 1 2] [--budget 600]
      [--nmpc-iter 10] [--set <hydra overrides>] [--results docs/results/nonlinear_cstr.json]
      python benchmarks/nonlinear.py --from <a recorded run's JSON> --results <file>

Per seed: ``torchrl-pc train plant=<plant> seed=<s>`` (every other default, or those
``--set`` overrides: an alternative measured by the same harness), its wall time
and frames to solved, and the deployed controller's (the actor inside its trim) mean IAE
on the plant's solved-criterion episodes (``wide_range_scaled``: 11 setpoints across the
outputs the input box holds, from its bottom, middle and top). The baselines run the same
episodes once (they are deterministic). ``--results`` writes the tables (controllers,
training, targets) and the raw numbers to a results file for ``docs/nonlinear.md``
(``tools/results_pages.py``); ``--from`` renders that file from a recorded run's numbers
(a results file, or the JSON the script wrote before results files) with that run's
provenance, without running anything.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))

from provenance import write_results  # noqa: E402  (benchmarks/provenance.py)

from torchrl_pc.baselines.nmpc import NMPCController  # noqa: E402
from torchrl_pc.baselines.operating_point import linear_mpc, linear_pi  # noqa: E402
from torchrl_pc.evaluation.criterion import criterion_for, mpc_horizon_for  # noqa: E402
from torchrl_pc.evaluation.report import deployed_controller  # noqa: E402
from torchrl_pc.plants import make_plant  # noqa: E402
from torchrl_pc.training import train  # noqa: E402
from torchrl_pc.training.recipe import compose_recipe  # noqa: E402


def tables(plant: str, criterion: str, episodes: int, rows: dict, learned: list) -> dict:
    """The page's tables from the baselines' ``rows`` and the ``learned`` runs' numbers."""
    med = statistics.median(r["mean_iae"] for r in learned)
    oracle = next(v["mean_iae"] for k, v in rows.items() if k.startswith("NMPC"))
    mpc = next(v["mean_iae"] for k, v in rows.items() if k.startswith("MPC"))
    each = ", ".join(f"{r['mean_iae']:.4g}" for r in learned)
    none = "" if any(r["solved"] for r in learned) else ", none solved"
    controllers = [[
        f"learned (deployed with its trim), median of {len(learned)} seeds ({each}){none}",
        f"{med:.3g}", ", ".join(f"{r['settled_fraction']:.2f}" for r in learned),
        f"{med / oracle:.2f}x",
    ]]  # fmt: skip
    controllers += [[name, f"{r['mean_iae']:.3g}", f"{r['settled_fraction']:.2f}",
                     f"{r['mean_iae'] / oracle:.2f}x"] for name, r in rows.items()]  # fmt: skip
    training = [
        [r["seed"], r["solved"], f"{r['frames']:,}", f"{r['wall_time_s']:.0f}",
         f"{r['mean_iae']:.4g}", f"{r['settled_fraction']:.2f}"]
        for r in learned
    ]  # fmt: skip
    targets = [
        ["learned median IAE <= 0.8x the linearised MPC's", f"{med / mpc:.2f}x",
         "met" if med <= 0.8 * mpc else "not met"],
        ["learned median IAE within 1.2x the NMPC oracle's", f"{med / oracle:.2f}x",
         "met" if med <= 1.2 * oracle else "not met"],
    ]  # fmt: skip
    return {
        "controllers": {
            "columns": [f"controller (`{plant}`, `{criterion}`, {episodes} episodes)",
                        "mean IAE", "settled (per seed)", "vs NMPC oracle"],
            "rows": controllers,
        },
        "training": {
            "columns": ["seed", "solved", "frames (to solved, or run)", "wall s",
                        "deployed IAE", "settled"],
            "rows": training,
        },
        "targets": {"columns": ["target", "measured", ""], "rows": targets},
    }  # fmt: skip


def render_recorded(source: Path, results: Path) -> None:
    """Write ``results`` from the recorded run ``source`` (nothing is run): a results file,
    or the JSON this script wrote before results files (its provenance at the top level,
    33 criterion episodes)."""
    old = json.loads(source.read_text())
    data = old.get("data") or {**old, "episodes": 33}
    keep = {k: data[k] for k in ("plant", "criterion", "episodes", "baselines", "learned")}
    t = tables(keep["plant"], keep["criterion"], keep["episodes"], keep["baselines"],
               keep["learned"])  # fmt: skip
    rerun = f"python benchmarks/nonlinear.py --plant {keep['plant']} --results {results}"
    t["controllers"]["notes"] = [
        "Rendered with `--from` from the numbers of the run recorded below; to run it "
        f"again: `{rerun}`."
    ]
    write_results(results, "nonlinear.py", t, data=keep, recorded=old.get("provenance") or old)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--plant", default="cstr")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--budget", type=float, default=600.0, help="seconds per training run")
    parser.add_argument("--nmpc-iter", type=int, default=10, help="L-BFGS-B iterations a step")
    parser.add_argument("--set", nargs="*", default=[], help="extra hydra overrides")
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
    torch.set_num_threads(1)
    plant = make_plant(args.plant)
    crit = criterion_for(plant)
    horizon = mpc_horizon_for(plant)
    rows = {}
    t0 = time.perf_counter()
    for name, ctrl in (
        ("PI (SIMC), linearised", linear_pi(plant)),
        (f"MPC + KF (N={horizon}), linearised", linear_mpc(plant, horizon=horizon)),
        (
            f"NMPC, true model (N={horizon}, oracle)",
            NMPCController(plant, horizon=horizon, max_iter=args.nmpc_iter),
        ),
    ):
        start = time.perf_counter()
        res = crit.evaluate(ctrl, plant)
        rows[name] = {
            "mean_iae": res["summary"]["mean_iae"],
            "settled_fraction": res["summary"]["settled_fraction"],
            "eval_s": time.perf_counter() - start,
        }
        print(f"{name}: IAE {rows[name]['mean_iae']:.4g}, settled "
              f"{rows[name]['settled_fraction']:.2f} ({rows[name]['eval_s']:.0f} s)")  # fmt: skip
    learned = []
    for seed in args.seeds:
        with tempfile.TemporaryDirectory() as tmp:
            cfg = compose_recipe(
                "ddpg_siso" if plant.n_y == 1 else "ddpg_mimo",
                [f"plant={args.plant}", f"seed={seed}", "logger.backend=none",
                 f"eval.max_wall_time_s={args.budget}", *args.set],
            )  # fmt: skip
            s = train(cfg, Path(tmp) / "run", progress=False)
            res = crit.evaluate(deployed_controller(Path(tmp) / "run"), plant, **s["eval_env"])
        learned.append(
            {
                "seed": seed,
                "solved": s["solved"],
                "frames": s["frames"],
                "wall_time_s": s["wall_time_s"],
                "mean_iae": res["summary"]["mean_iae"],
                "settled_fraction": res["summary"]["settled_fraction"],
            }
        )
        print(f"seed {seed}: solved {s['solved']} at {s['frames']} frames in "
              f"{s['wall_time_s']:.0f} s; deployed IAE {learned[-1]['mean_iae']:.4g}")  # fmt: skip
    t = tables(args.plant, crit.name, len(crit.y0), rows, learned)
    for table in t.values():
        print("\n| " + " | ".join(table["columns"]) + " |\n" + "|---" * len(table["columns"]) + "|")
        for row in table["rows"]:
            print("| " + " | ".join(str(c) for c in row) + " |")
    print(f"\ntotal {time.perf_counter() - t0:.0f} s")
    if args.results:
        data = {"plant": args.plant, "criterion": crit.name, "episodes": len(crit.y0),
                "baselines": rows, "learned": learned}  # fmt: skip
        write_results(args.results, "nonlinear.py", t, data=data)
        print(f"results: {args.results}")


if __name__ == "__main__":
    main()
