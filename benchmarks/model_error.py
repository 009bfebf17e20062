"""Model error: nominal-trained and family-trained controllers against SIMC PI, MPC + KF
and the true-plant MPC oracle on the model-error grid, over seeds.

Run:  python benchmarks/model_error.py --plant fopdt --seeds 0 1 2 [--out runs/model_error]
      [--kinds nominal robust memory] [--results docs/results/model_error_fopdt.json]
      [--family-gain 0.8 1.2]

For each seed it trains (or reuses, where ``<out>/<plant>_<kind>_s<seed>`` holds a
finished run trained on this commit: ``provenance.reusable``) a run of each kind: on the
nominal plant (``nominal``: ``plant=<plant>``), on its family (``robust``:
``preset=robust``) and on its family with a policy with memory (``memory``:
``preset=robust agent.memory=gru``), then runs every deployed controller, and once the
model-based baselines designed on the model, on the true plants of
``torchrl_pc.evaluation.model_error.model_error_grid`` (the nominal episodes). It prints,
per variant, the median over seeds of each controller's median IAE, its worst IAE, the
least settled fraction and the limit-cycling episodes (summed over seeds), then the
worst IAE over the grid, the nominal price of robustness and the training times.
``--jobs 2`` trains two runs at once (one torch thread each). On a nonlinear plant
(``--plant cstr``) the oracle is the NMPC given each true plant, and a variant whose true
plant the fixed-step integrator cannot follow is left out, with why, in the notes;
``--family-gain 0.8 1.2`` narrows the family runs' gain range where preset=robust's
reaches such plants.
"""

from __future__ import annotations

import argparse
import os
import shutil
import signal
import statistics
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))
from provenance import mark_trained, reusable, write_results  # noqa: E402  (benchmarks/provenance.py)

#: Each kind of run: its overrides and its column in the table.
KINDS = {
    "nominal": ([], "nominal-trained"),
    "robust": (["preset=robust"], "family-trained"),
    "memory": (["preset=robust", "agent.memory=gru"], "family-trained GRU"),
}
DEFAULT_KINDS = ("nominal", "robust")


def train_missing(plant: str, seeds, out: Path, jobs: int, frames=None, kinds=DEFAULT_KINDS,
                  family_gain=None):  # fmt: skip
    """Train every run of the study that this commit has not finished yet, ``jobs`` at a
    time (``frames``: a smaller budget than the recipe's, for a smoke run); a run of
    another commit is trained again (``provenance.reusable``)."""
    budget = [] if frames is None else [f"collector.total_frames={frames}"]
    todo = []
    for seed in seeds:
        for kind in kinds:
            extra = KINDS[kind][0]
            if family_gain is not None and kind != "nominal":
                extra = [*extra, f"plant.family.gain=[{family_gain[0]},{family_gain[1]}]"]
            run = out / f"{plant}_{kind}_s{seed}"
            if not reusable(run):
                if run.exists():
                    print(f"training {run} again: not a finished run of this commit")
                    shutil.rmtree(run)
                todo.append(
                    (
                        run,
                        [
                            sys.executable,
                            str(ROOT / "recipes" / "ddpg_siso.py"),
                            f"plant={plant}",
                            *extra,
                            f"seed={seed}",
                            "logger.backend=none",
                            f"run_dir={run}",
                            *budget,
                        ],
                    )
                )
    env = {**os.environ, "OMP_NUM_THREADS": "1", "WANDB_MODE": "offline"}
    while todo:
        batch, todo = todo[:jobs], todo[jobs:]
        quiet = {"stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL}
        procs = [subprocess.Popen(c, env=env, **quiet) for _, c in batch]
        try:
            for p, (run, c) in zip(procs, batch, strict=True):
                if p.wait() != 0:
                    raise SystemExit(f"training failed (run it alone to see why): {' '.join(c)}")
                mark_trained(run)
        finally:  # stopped (a signal, a failed run): no training outlives the study
            for p in procs:
                if p.poll() is None:
                    p.terminate()  # the recipe saves its checkpoint and exits
            for p in procs:
                p.wait()


def evaluate(plant_name: str, seeds, out: Path, names=None, kinds=DEFAULT_KINDS) -> dict:
    import torch

    from torchrl_pc.evaluation.model_error import model_error_grid, run_model_error
    from torchrl_pc.evaluation.report import (
        controllers_for,
        model_error_controllers,
        resolve_mpc_horizon,
    )
    from torchrl_pc.run_record import RunRecord

    torch.set_num_threads(1)
    results: dict = {"runs": {}, "baselines": None}
    for seed in seeds:
        for kind in kinds:
            run = out / f"{plant_name}_{kind}_s{seed}"
            record = RunRecord.read(run)
            s, plant, policy = record.summary, record.plant, record.policy()
            horizon = resolve_mpc_horizon(plant, None)
            ctrls = controllers_for(
                plant,
                policy,
                mpc_horizon=horizon,
                trim=record.trim,
                layout=record.layout,
            )
            cols = model_error_controllers(ctrls, plant, mpc_horizon=horizon)
            learned = next(iter(cols))
            if results["baselines"] is not None:
                cols = {learned: cols[learned]}
            variants = [v for v in model_error_grid(plant) if names is None or v.name in names]
            grid = run_model_error(cols, plant, variants=variants, **s["eval_env"])
            for v in [v for v, row in grid.items() if "skipped" in row[learned]]:
                results.setdefault("skipped", {})[v] = grid.pop(v)[learned]["skipped"]
            if results["baselines"] is None:
                results["baselines"] = {
                    v: {c: r for c, r in row.items() if c != learned} for v, row in grid.items()
                }
            results["runs"][(kind, seed)] = {
                "grid": {v: row[learned] for v, row in grid.items()},
                "solved": s["solved"],
                "wall_s": s["wall_time_s"] if s["solved"] else s["total_wall_time_s"],
            }
    return results


def table(results: dict, seeds: list[int], kinds=DEFAULT_KINDS) -> dict:
    """The grid as a results-file table: ``columns``, ``rows`` (the cells as printed) and
    ``notes`` (each controller's worst case, least settled, nominal IAE and training)."""
    base = results["baselines"]
    variants = list(base)
    cols = [(KINDS[k][1], k) for k in kinds]
    names = [c for c, _ in cols] + list(next(iter(base.values())))

    def cell(rows: list[dict]) -> str:
        med = statistics.median(r["median_iae"] for r in rows)
        worst = statistics.median(r["worst_iae"] for r in rows)
        settled = min(r["frac_settled"] for r in rows)
        cycles = sum(r["limit_cycles"] for r in rows)
        return f"{med:.3g} / {worst:.3g} / {settled:.2f} / {cycles}"

    rows = []
    for v in variants:
        cells = [cell([results["runs"][(k, s)]["grid"][v] for s in seeds]) for _, k in cols]
        cells += [cell([base[v][c]]) for c in base[v]]
        rows.append([v, *cells])
    notes = []
    for label, kind in cols:
        runs = [r for (k, _), r in results["runs"].items() if k == kind]
        worst = [max(r["grid"][v]["worst_iae"] for v in variants) for r in runs]
        settled = [min(r["grid"][v]["frac_settled"] for v in variants) for r in runs]
        nominal = [r["grid"]["nominal"]["median_iae"] for r in runs]
        times = [r["wall_s"] for r in runs]
        solved = sum(r["solved"] for r in runs)
        notes.append(
            f"{label}: worst IAE over the grid {statistics.median(worst):.3g} (median of seeds), "
            f"least settled {min(settled):.2f}, nominal median IAE "
            f"{statistics.median(nominal):.3g}, trained {statistics.median(times):.0f} s "
            f"(median; solved {solved}/{len(times)})"
        )
    for c in base["nominal"]:
        worst = max(base[v][c]["worst_iae"] for v in variants)
        settled = min(base[v][c]["frac_settled"] for v in variants)
        notes.append(f"{c}: worst IAE over the grid {worst:.3g}, least settled {settled:.2f}")
    by_reason: dict[str, list[str]] = {}  # the variants one failure skips, named once
    for v, why in results.get("skipped", {}).items():
        by_reason.setdefault(why, []).append(v)
    notes += [f"not run ({'; '.join(vs)}): {why}" for why, vs in by_reason.items()]
    return {"columns": ["variant", *names], "rows": rows, "notes": notes}


def _worst(rows: list[dict]) -> float:
    """The worst IAE over the grid of one run (``rows``: its cells, one per variant)."""
    return max(r["worst_iae"] for r in rows)


def summary(results: dict, plant: str, seeds: list[int], kinds=DEFAULT_KINDS) -> dict:
    """The study in one row per table, for the page's cross-plant summaries: ``family``
    (family-trained against nominal-trained, where both ran) and ``memory`` (the GRU
    against the family-trained MLP, where both ran); each learned figure the median over
    seeds, limit cycles summed over seeds and variants."""
    base = results["baselines"]
    variants = list(base)
    pi = next(c for c in base["nominal"] if c.startswith("PI"))
    mpc = next(c for c in base["nominal"] if c.startswith("MPC (N="))
    worst_base = {c: _worst([base[v][c] for v in variants]) for c in (pi, mpc)}

    def runs(kind: str) -> list[dict]:
        return [results["runs"][(kind, s)] for s in seeds]

    def worst(kind: str) -> float:
        return statistics.median(_worst(list(r["grid"].values())) for r in runs(kind))

    def nominal(kind: str) -> float:
        return statistics.median(r["grid"]["nominal"]["median_iae"] for r in runs(kind))

    def cycles(kind: str) -> int:
        return sum(r["grid"][v]["limit_cycles"] for r in runs(kind) for v in variants)

    def settled(kind: str) -> str:
        least = min(r["grid"][v]["frac_settled"] for r in runs(kind) for v in variants)
        return f"{'**yes**' if least == 1.0 else 'no'} ({least:.2f}; {cycles(kind)})"

    def trained(kind: str, count: bool) -> str:
        done = [r for r in runs(kind) if r["solved"]]
        time = statistics.median(r["wall_s"] for r in runs(kind))
        if count:
            return f"{len(done)}/{len(seeds)}, {time:.0f} s"
        return f"{time:.0f} s" + ("" if len(done) == len(seeds) else f" ({len(done)} solved)")

    def price(kind: str) -> str:
        ours, theirs = nominal(kind), nominal("nominal")
        return f"{ours:.3g} / {theirs:.3g} ({ours / theirs:.2f}x)"

    name = f"`{plant}`" + (
        "" if len(seeds) == 3 else f" ({len(seeds)} seed{'s' * (len(seeds) > 1)})"
    )
    tables = {}
    if {"nominal", "robust"} <= set(kinds):
        tables["family"] = {
            "columns": [
                "plant",
                "limit-cycling episodes over the grid (nominal-trained -> family-trained)",
                "worst IAE over the grid: family / PI / MPC",
                "nominal IAE: family / nominal-trained",
                "time to solved: family / nominal",
            ],
            "rows": [
                [
                    name,
                    f"{cycles('nominal')} -> {cycles('robust')}",
                    f"{worst('robust'):.3g} / {worst_base[pi]:.3g} / {worst_base[mpc]:.3g}",
                    price("robust"),
                    f"{trained('robust', False)} / {trained('nominal', False)}",
                ]
            ],
        }
    if {"nominal", "robust", "memory"} <= set(kinds):
        four = [worst("memory"), worst("robust"), worst_base[pi], worst_base[mpc]]
        cells = [f"{w:.3g}" for w in four]
        if four.count(min(four)) == 1:  # bold the one least worst case
            cells[four.index(min(four))] = f"**{cells[four.index(min(four))]}**"
        tables["memory"] = {
            "columns": [
                "plant",
                "settled on every variant (least settled; limit-cycling episodes): GRU / MLP",
                "worst IAE over the grid: GRU / MLP / PI / MPC",
                "nominal IAE: GRU / nominal-trained",
                f"solved ({len(seeds)} seeds), median time: GRU / MLP",
            ],
            "rows": [
                [
                    name,
                    f"{settled('memory')} / {settled('robust')}",
                    " / ".join(cells),
                    price("memory"),
                    f"{trained('memory', True)} / {trained('robust', True)}",
                ]
            ],
        }
    return tables


def markdown(t: dict) -> str:
    lines = ["| " + " | ".join(t["columns"]) + " |", "|---" * len(t["columns"]) + "|"]
    lines += ["| " + " | ".join(r) + " |" for r in t["rows"]]
    return "\n".join([*lines, "", *t["notes"]])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--plant", default="fopdt")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--out", type=Path, default=Path("runs/model_error"))
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--frames", type=int, help="training budget (default: the recipe's)")
    parser.add_argument("--variants", nargs="+", help="a subset of the grid, by name")
    parser.add_argument("--kinds", nargs="+", choices=list(KINDS), default=list(DEFAULT_KINDS))
    parser.add_argument(
        "--family-gain",
        type=float,
        nargs=2,
        metavar=("LO", "HI"),
        help="the family runs' gain range instead of preset=robust's",
    )
    parser.add_argument("--results", type=Path, help="write a results file (docs/results/)")
    args = parser.parse_args()
    # SIGTERM (a kill, a cancelled job) unwinds like Ctrl-C, so the runs in training stop too
    signal.signal(signal.SIGTERM, lambda signum, frame: sys.exit(128 + signum))
    args.out.mkdir(parents=True, exist_ok=True)
    train_missing(args.plant, args.seeds, args.out, args.jobs, args.frames, args.kinds,
                  args.family_gain)  # fmt: skip
    results = evaluate(args.plant, args.seeds, args.out, args.variants, args.kinds)
    print(f"{args.plant}, seeds {args.seeds}: median IAE / worst IAE / least settled / "
          "limit-cycling episodes (the learned: medians over seeds, least, sum)")  # fmt: skip
    grid = table(results, args.seeds, args.kinds)
    print(markdown(grid))
    for t in summary(results, args.plant, args.seeds, args.kinds).values():
        print("\n" + markdown({**t, "notes": []}))
    if args.results is not None:
        data = {f"{k} s{seed}": r for (k, seed), r in results["runs"].items()}
        tables = {"grid": grid, **summary(results, args.plant, args.seeds, args.kinds)}
        write_results(args.results, "model_error.py", tables,
                      data={"runs": data, "baselines": results["baselines"],
                            "skipped": results.get("skipped", {})})  # fmt: skip
        print(f"results: {args.results}")


if __name__ == "__main__":
    main()
