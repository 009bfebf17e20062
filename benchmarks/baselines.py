"""The learned controller against every baseline of the report, scenario by scenario.

Run:  python benchmarks/baselines.py [--recipe ddpg_siso] [--set preset=noise_robust ...]
      [--seed 0] [--run-dir runs/baselines_ddpg_siso]
      [--results docs/results/baselines_siso.json]

Trains the recipe (``make report``: ``--recipe ddpg_siso --set preset=noise_robust``;
``make report-mimo``: ``--recipe ddpg_mimo``) into ``--run-dir``, or reuses the finished
run there (its ``summary.json``), then evaluates it as ``recipes/evaluate.py`` does (every
scenario of the plant; the estimator baselines tuned to each scenario's stated noise;
the report in ``<run-dir>/report/``). Prints one table, and with ``--results`` writes it
to a results file for ``docs/benchmarks/baselines.md`` (``tools/results_pages.py``):
the mean IAE per episode of every controller on every scenario, the best baseline of
each scenario in bold, and the deployed learned controller (inside its trim where the
run has one) over that best baseline.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from torchrl_pc.evaluation.report import best_baseline, evaluate_run
from torchrl_pc.training import compose_recipe, train

sys.path.insert(0, str(Path(__file__).resolve().parent))
from provenance import write_results  # noqa: E402  (benchmarks/provenance.py)


def deployed(controllers) -> str:
    """The learned controller a run is judged as: inside its trim where it has one."""
    return "ddpg + trim" if "ddpg + trim" in controllers else "ddpg"


def table(metrics: dict) -> tuple[list[str], list[list[str]]]:
    """Columns and rows: one row per scenario, the mean IAE of each controller (the best
    baseline in bold) and the deployed learned controller over the best baseline."""
    scenarios = [s for s in metrics if s != "model_error"]
    ctrls = list(metrics[scenarios[0]])
    learned = deployed(ctrls)
    rows = []
    for name in scenarios:
        per = metrics[name]
        best, best_iae = best_baseline(per)
        cells = [f"**{per[c]['mean_iae']:.3g}**" if c == best else f"{per[c]['mean_iae']:.3g}"
                 for c in ctrls]  # fmt: skip
        ratio = per[learned]["mean_iae"] / best_iae
        rows.append([name, *cells, f"**{ratio:.2f}x**" if ratio <= 1 else f"{ratio:.2f}x"])
    return ["scenario", *ctrls, f"{learned} / best baseline"], rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--recipe", default="ddpg_siso", choices=["ddpg_siso", "ddpg_mimo"])
    parser.add_argument("--set", nargs="*", default=[], help="hydra overrides of the recipe")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--run-dir", type=Path, help="default: runs/baselines_<recipe>")
    parser.add_argument("--results", type=Path, help="write a results file (docs/results/)")
    args = parser.parse_args()
    run_dir = args.run_dir or Path("runs") / f"baselines_{args.recipe}"
    summary_path = run_dir / "summary.json"
    if summary_path.is_file():
        print(f"reusing the finished run in {run_dir}")
        summary = json.loads(summary_path.read_text())
    else:
        overrides = [*args.set, f"seed={args.seed}", "logger.backend=none"]
        summary = train(compose_recipe(args.recipe, overrides), run_dir, progress=False)
    t0 = time.perf_counter()
    metrics = evaluate_run(run_dir)
    evaluated_s = time.perf_counter() - t0
    columns, rows = table(metrics)
    print("| " + " | ".join(columns) + " |\n" + "|---" * len(columns) + "|")
    for row in rows:
        print("| " + " | ".join(row) + " |")
    trained = (
        f"solved at {summary['frames']:,} frames ({summary['wall_time_s']:.0f} s of wall time)"
        if summary["solved"]
        else f"not solved in {summary['total_frames']:,} frames"
    )
    note = (
        f"`{args.recipe}` {' '.join(args.set) or '(defaults)'}, seed {args.seed}: "
        f"{trained}, {summary['total_frames']:,} frames in all; the report took "
        f"{evaluated_s:.0f} s. Mean IAE per episode over every episode and noise seed; bold: "
        "the best baseline of the scenario (and a ratio at or below 1)."
    )
    print(f"\n{note}")
    if args.results is not None:
        tables = {"scenarios": {"columns": columns, "rows": rows, "notes": [note]}}
        write_results(args.results, "baselines.py", tables, data=metrics)
        print(f"results: {args.results}")


if __name__ == "__main__":
    main()
