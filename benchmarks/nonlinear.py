"""A nonlinear plant learned with the recipe defaults, beside the controllers an engineer
would deploy (SIMC PI and MPC + Kalman filter designed on the linearisation at the
operating point) and the NMPC oracle with the true model, on the same wide-range episodes.

Run:  python benchmarks/nonlinear.py [--plant cstr] [--seeds 0 1 2] [--budget 600]
      [--nmpc-iter 10] [--out results.json]

Per seed: ``torchrl-pc train plant=<plant> seed=<s>`` (every other default), its wall time
and frames to solved, and the deployed controller's (the actor inside its trim) mean IAE
on the plant's solved-criterion episodes (``wide_range_scaled``: 11 setpoints across the
outputs the input box holds, from its bottom, middle and top). The baselines run the same
episodes once (they are deterministic).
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

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from provenance import stamp  # noqa: E402  (benchmarks/provenance.py)

from torchrl_pc.baselines import PIController  # noqa: E402
from torchrl_pc.baselines.nmpc import NMPCController  # noqa: E402
from torchrl_pc.baselines.operating_point import linear_mpc, on_plant  # noqa: E402
from torchrl_pc.evaluation.criterion import criterion_for, mpc_horizon_for  # noqa: E402
from torchrl_pc.evaluation.report import deployed_controller  # noqa: E402
from torchrl_pc.plants import make_plant  # noqa: E402
from torchrl_pc.training import train  # noqa: E402
from torchrl_pc.training.recipe import compose_recipe  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--plant", default="cstr")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--budget", type=float, default=600.0, help="seconds per training run")
    parser.add_argument("--nmpc-iter", type=int, default=10, help="L-BFGS-B iterations a step")
    parser.add_argument("--out", type=Path, default=None, help="write the results as JSON")
    args = parser.parse_args()
    torch.set_num_threads(1)
    plant = make_plant(args.plant)
    crit = criterion_for(plant)
    horizon = mpc_horizon_for(plant)
    rows = {}
    t0 = time.perf_counter()
    for name, ctrl in (
        ("PI (SIMC), linearised", on_plant(lambda m: PIController(m, tuning="simc"), plant)),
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
                 f"eval.max_wall_time_s={args.budget}"],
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
    med = statistics.median(r["mean_iae"] for r in learned)
    oracle = next(v["mean_iae"] for k, v in rows.items() if k.startswith("NMPC"))
    mpc = next(v["mean_iae"] for k, v in rows.items() if k.startswith("MPC"))
    print()
    print(f"| controller ({args.plant}, {crit.name}, {len(crit.y0)} episodes) | mean IAE | "
          "settled | vs NMPC oracle |")  # fmt: skip
    print("|---|---|---|---|")
    print(f"| learned (median of {len(learned)} seeds, deployed with its trim) | {med:.4g} | "
          f"{min(r['settled_fraction'] for r in learned):.2f} (worst seed) | "
          f"{med / oracle:.2f}x |")  # fmt: skip
    for name, r in rows.items():
        print(f"| {name} | {r['mean_iae']:.4g} | {r['settled_fraction']:.2f} | "
              f"{r['mean_iae'] / oracle:.2f}x |")  # fmt: skip
    print(
        f"\nlearned / linearised MPC: {med / mpc:.2f}x (target <= 0.8x); learned / oracle: "
        f"{med / oracle:.2f}x (target <= 1.2x); total {time.perf_counter() - t0:.0f} s"
    )
    if args.out:
        args.out.write_text(
            json.dumps(
                {
                    **stamp("nonlinear.py"),
                    "plant": args.plant,
                    "criterion": crit.name,
                    "baselines": rows,
                    "learned": learned,
                },
                indent=2,
            )
        )


if __name__ == "__main__":
    main()
