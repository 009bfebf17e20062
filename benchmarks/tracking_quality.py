"""Tracking quality of trained policies over seeds, beside PI, MPC and deadbeat.

Run:  python benchmarks/tracking_quality.py [--recipe ddpg_siso] [--preset noise_robust]
      [--seeds 0 1 2 3 4] [--scenarios nominal unseen_setpoints output_noise_0.1 ...]
      [--set key=value ...] [--results docs/results/tracking_quality_siso.json]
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
``--results`` writes both tables, the seeds' and the targets' (``TARGETS``), to a
results file for the docs page.
"""

from __future__ import annotations

import argparse
import logging
import statistics
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

from torchrl_pc.evaluation.estimators import estimator_baselines
from torchrl_pc.evaluation.report import controllers_for, resolve_mpc_horizon
from torchrl_pc.evaluation.scenarios import run_scenario, scenarios_for
from torchrl_pc.run_record import RunRecord
from torchrl_pc.training import compose_recipe, train

sys.path.insert(0, str(Path(__file__).resolve().parent))
from provenance import write_results  # noqa: E402  (benchmarks/provenance.py)

SISO = ["nominal", "unseen_setpoints", "output_noise_0.1", "output_noise_0.3", "input_noise_0.1"]


@dataclass(frozen=True)
class Target:
    """A target of the evaluation issue: the deployed controller's median over seeds of
    ``metric`` on ``scenario`` at most ``factor`` x the ``reference`` controller's (a name
    prefix; ``"best"``: the scenario's best baseline; ``None`` with ``frac_settled``: every
    episode settled on every seed)."""

    scenario: str
    reference: str | None
    factor: float = 1.0
    metric: str = "mean_iae"


TARGETS = {
    "ddpg_siso": [
        Target("nominal", "deadbeat", 1.5, "mean_settling_step"),
        Target("nominal", "deadbeat", 1.2),
        Target("output_noise_0.1", "MPC (N="),
        Target("output_noise_0.3", "MPC (N="),
        Target("output_noise_0.1", "best"),
        Target("output_noise_0.3", "best"),
        Target("unseen_setpoints", None, metric="frac_settled"),
    ],
    "ddpg_mimo": [
        Target("nominal", "MPC (N=", 1.2),
        Target("nominal", "best", 1.2),
        Target("mimo_output_noise", "best", 1.2),
    ],
}
#: The evaluation issue's training budget: solved with the recipe defaults within this.
SOLVE_WITHIN_S = {"ddpg_mimo": 600.0}


def evaluate(run_dir: Path, scenarios: list[str], baselines: bool) -> dict[str, dict]:
    """Each controller's scenario summaries (``run_scenario``'s) on the run's plant."""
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
            out.setdefault(cname, {})[name] = s
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--recipe", default="ddpg_siso")
    parser.add_argument("--preset", default="noise_robust")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    parser.add_argument("--scenarios", nargs="+", default=None)
    parser.add_argument("--set", nargs="*", default=[], help="extra hydra overrides")
    parser.add_argument("--results", type=Path, help="write a results file (docs/results/)")
    args = parser.parse_args()
    logging.getLogger("torchrl").setLevel(logging.WARNING)  # keep the table on stdout clean
    scenarios = args.scenarios or (SISO if args.recipe == "ddpg_siso" else ["nominal"])

    head = f"{'controller':<24} {'seed':>4} {'solved':>6} {'wall s':>7}"
    print(head + "".join(f" {s:>18}" for s in scenarios))
    columns = ["controller", "seed", "solved", "wall s", *scenarios]
    table: list[list[str]] = []
    base: dict[str, dict] = {}
    learned: dict[str, list[dict]] = {}
    runs: list[dict] = []
    for i, seed in enumerate(args.seeds):
        overrides = [f"preset={args.preset}", f"seed={seed}", "logger.backend=none", *args.set]
        cfg = compose_recipe(args.recipe, overrides)
        with tempfile.TemporaryDirectory() as d:
            s = train(cfg, d, progress=False)
            res = evaluate(Path(d), scenarios, baselines=i == 0)
        keys = ("solved", "frames", "wall_time_s", "total_wall_time_s")
        runs.append({"seed": seed, **{k: s[k] for k in keys}})
        for cname, per in res.items():
            if not cname.startswith("ddpg"):  # the baselines do not depend on the seed
                base[cname] = per
                table.append(_row(cname, "-", "-", "-", per, scenarios))
                print(_line(table[-1]))
        for cname, per in res.items():
            if cname.startswith("ddpg"):
                learned.setdefault(cname, []).append(per)
                label = cname if args.preset == "fast" else f"{cname} {args.preset}"
                wall = f"{s['total_wall_time_s']:.1f}"
                table.append(_row(label, str(seed), str(s["solved"]), wall, per, scenarios))
                print(_line(table[-1]), flush=True)
    for cname, per_seed in learned.items():
        median = {sc: _median(per_seed, sc) for sc in scenarios}
        label = "median" if len(learned) == 1 else f"median {cname}"
        table.append(_row(label, "", "", "", median, scenarios))
        print(_line(table[-1]))
    deployed = "ddpg + trim" if "ddpg + trim" in learned else "ddpg"
    targets = targets_table(args.recipe, runs, learned[deployed], base, scenarios)
    for row in targets:
        print("| " + " | ".join(row) + " |")
    if args.results is not None:
        note = ("IAE per episode over every episode and noise seed; a percentage is the "
                "share of settled episodes where it is not all; the baselines do not depend "
                "on the seed; `wall s` is the whole run")  # fmt: skip
        tables = {
            "seeds": {"columns": columns, "rows": table, "notes": [note]},
            "targets": {"columns": ["target", "measured", "verdict"], "rows": targets,
                        "notes": [f"the deployed controller: `{deployed}`, medians over "
                                  f"seeds {' '.join(map(str, args.seeds))}"]},
        }  # fmt: skip
        data = {"runs": runs, "learned": learned, "baselines": base}
        write_results(args.results, "tracking_quality.py", tables, data=data)
        print(f"results: {args.results}")


def _median(per_seed: list[dict], sc: str) -> dict:
    keys = ("mean_iae", "frac_settled", "mean_settling_step")
    return {k: statistics.median(r[sc][k] for r in per_seed) for k in keys}


def _row(label, seed, solved, wall, per: dict, scenarios) -> list[str]:
    return [label, seed, solved, wall, *(_cell(per[sc]) for sc in scenarios)]


def _line(row: list[str]) -> str:
    return f"{row[0]:<24} {row[1]:>4} {row[2]:>6} {row[3]:>7}" + "".join(
        f" {c:>18}" for c in row[4:]
    )


def _cell(summary: dict) -> str:
    iae, settled = summary["mean_iae"], summary["frac_settled"]
    return f"{iae:.2f}" if settled == 1.0 else f"{iae:.2f} ({settled:.0%})"


def targets_table(recipe, runs, deployed: list[dict], base: dict, scenarios) -> list[list[str]]:
    """One row per target of ``recipe`` that this run measured: the target with its
    reference figure, what the deployed controller did (median over seeds, and the range
    where there are several), and whether it is met (on the median; every seed too)."""
    n = len(runs)
    solved = [r for r in runs if r["solved"]]
    within = SOLVE_WITHIN_S.get(recipe)
    fast = [r for r in solved if within is None or r["wall_time_s"] <= within]
    when = "; ".join(f"seed {r['seed']}: {r['frames']:,} frames, {r['wall_time_s']:.0f} s"
                     for r in solved[:3])  # fmt: skip
    goal = "solved" + (f" with the recipe defaults within {within / 60:.0f} min" if within else "")
    rows = [[goal, f"{len(solved)} of {n} seeds ({when or 'none'})",
             "met" if len(fast) == n else "**not met**"]]  # fmt: skip
    for t in TARGETS.get(recipe, []):
        if t.scenario not in scenarios:
            continue
        values = [r[t.scenario][t.metric] for r in deployed]
        med = statistics.median(values)
        spread = f"; {min(values):.3g}-{max(values):.3g} over {n} seeds" if n > 1 else ""
        if t.reference is None:  # every episode settled
            every = all(v == 1.0 for v in values)
            spread = f"; {min(values):.0%}-{max(values):.0%} over {n} seeds" if n > 1 else ""
            rows.append([f"`{t.scenario}` all settled", f"median {med:.0%}{spread}",
                         "met" if every else "**not met**"])  # fmt: skip
            continue
        ref_name, ref = _reference(base, t)
        if ref_name is None:
            continue
        limit = t.factor * ref
        what = "mean settling step" if t.metric == "mean_settling_step" else "IAE"
        factor = "" if t.factor == 1.0 else f"{t.factor:g}x "
        target = f"{what} on `{t.scenario}` <= {factor}{ref_name}'s ({ref:.3g})"
        measured = f"{med:.3g} ({med / ref:.2f}x){spread}"
        every = all(v <= limit for v in values)
        verdict = "met" if every else ("met on the median, not on every seed"
                                       if med <= limit else "**not met**")  # fmt: skip
        rows.append([target, measured, verdict])
    return rows


def _reference(base: dict, t: Target) -> tuple[str | None, float]:
    """The reference controller of ``t`` and its figure (``None`` where it did not run)."""
    runs = {c: per[t.scenario][t.metric] for c, per in base.items() if t.scenario in per}
    if t.reference == "best":
        if not runs:
            return None, 0.0
        name = min(runs, key=runs.get)
        return f"the best baseline, {name}", runs[name]
    match = [c for c in runs if c.startswith(t.reference)]
    return (match[0], runs[match[0]]) if match else (None, 0.0)


if __name__ == "__main__":
    main()
