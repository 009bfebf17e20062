"""Tracking quality of trained policies over seeds, beside PI, MPC and deadbeat.

Run:  python benchmarks/tracking_quality.py [--recipe ddpg_siso] [--preset noise_robust]
      [--seeds 0 1 2 3 4] [--scenarios nominal unseen_setpoints output_noise_0.1 ...]
      [--set key=value ...]
The column:  python benchmarks/tracking_quality.py --recipe ddpg_mimo --preset fast
      --seeds 0 1 2 --scenarios nominal mimo_output_noise

For each seed it trains the recipe (hydra compose of torchrl_pc/recipes/config/<recipe>.yaml,
logger off) and runs the exported ``policy.pt2`` through the evaluation scenarios
of :mod:`torchrl_pc.evaluation.scenarios`; the classical controllers run once on
the same episodes. Prints one row per seed (IAE per scenario, and the share of
settled episodes where it is not 1) and the median over seeds. Targets of the
"Evaluation and baselines" issue (SISO): nominal IAE <= 1.2x deadbeat's, output
noise IAE <= MPC's, every unseen setpoint settled; (MIMO) IAE <= 1.2x MPC's. A run
trained with ``eval.trim_gain`` gets a ``ddpg + trim`` row beside the bare actor's.
"""

from __future__ import annotations

import argparse
import logging
import statistics
import tempfile
from pathlib import Path

from torchrl_pc.evaluation.estimators import estimator_baselines
from torchrl_pc.evaluation.report import controllers_for, resolve_mpc_horizon
from torchrl_pc.evaluation.scenarios import run_scenario, scenarios_for
from torchrl_pc.run_record import RunRecord
from torchrl_pc.training import compose_recipe, train

SISO = ["nominal", "unseen_setpoints", "output_noise_0.1", "output_noise_0.3", "input_noise_0.1"]


def evaluate(run_dir: Path, scenarios: list[str], baselines: bool) -> dict[str, dict]:
    record = RunRecord.read(run_dir)
    plant, kw, policy = record.plant, record.eval_env, record.policy()
    ctrls = controllers_for(plant, policy, trim=record.trim, layout=record.layout)
    if not baselines:
        ctrls = {c: f for c, f in ctrls.items() if c.startswith("ddpg")}
    all_sc = scenarios_for(plant)
    out: dict[str, dict] = {}
    for name in scenarios:
        sc_ctrls = dict(ctrls)
        if baselines:  # and the estimator baselines tuned to this scenario's stated noise
            horizon = resolve_mpc_horizon(plant, None)
            sc_ctrls.update(estimator_baselines(plant, all_sc[name], horizon=horizon))
        for cname, ctrl in sc_ctrls.items():
            s = run_scenario(all_sc[name], ctrl, plant, **kw)["summary"]
            out.setdefault(cname, {})[name] = (s["mean_iae"], s["frac_settled"])
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--recipe", default="ddpg_siso")
    parser.add_argument("--preset", default="noise_robust")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    parser.add_argument("--scenarios", nargs="+", default=None)
    parser.add_argument("--set", nargs="*", default=[], help="extra hydra overrides")
    args = parser.parse_args()
    logging.getLogger("torchrl").setLevel(logging.WARNING)  # keep the table on stdout clean
    scenarios = args.scenarios or (SISO if args.recipe == "ddpg_siso" else ["nominal"])

    head = f"{'controller':<24} {'seed':>4} {'solved':>6} {'wall s':>7}"
    print(head + "".join(f" {s:>18}" for s in scenarios))
    rows: dict[str, list[dict]] = {}
    for i, seed in enumerate(args.seeds):
        overrides = [f"preset={args.preset}", f"seed={seed}", "logger.backend=none", *args.set]
        cfg = compose_recipe(args.recipe, overrides)
        with tempfile.TemporaryDirectory() as d:
            s = train(cfg, d, progress=False)
            res = evaluate(Path(d), scenarios, baselines=i == 0)
        for cname, per in res.items():
            if not cname.startswith("ddpg"):  # the baselines do not depend on the seed
                print(
                    f"{cname:<24} {'-':>4} {'-':>6} {'-':>7}"
                    + "".join(_cell(*per[sc]) for sc in scenarios)
                )
        for cname, per in res.items():
            if cname.startswith("ddpg"):
                rows.setdefault(cname, []).append(per)
                label = cname if args.preset == "fast" else f"{cname} {args.preset}"
                print(
                    f"{label:<24} {seed:>4} {str(s['solved']):>6} "
                    f"{s['total_wall_time_s']:>7.1f}"
                    + "".join(_cell(*per[sc]) for sc in scenarios),
                    flush=True,
                )
    for cname, per_seed in rows.items():
        print(
            f"{'median' if len(rows) == 1 else 'median ' + cname:<24} {'':>4} {'':>6} {'':>7}"
            + "".join(
                _cell(
                    statistics.median(r[sc][0] for r in per_seed),
                    statistics.median(r[sc][1] for r in per_seed),
                )
                for sc in scenarios
            )
        )


def _cell(iae: float, settled: float) -> str:
    txt = f"{iae:.2f}" if settled == 1.0 else f"{iae:.2f} ({settled:.0%})"
    return f" {txt:>18}"


if __name__ == "__main__":
    main()
