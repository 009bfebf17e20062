"""Wall time and frames to *solved* on the paper machine, over seeds, per preset.

Run:  python benchmarks/time_to_solve.py [--seeds 0 1 2 3 4] [--presets fast sample_efficient]
      [--stability 20] [--max-wall 60] [--set key=value ...]
      [--implementations direct torchrl] [--results docs/results/time_to_solve.json]

For each preset and seed it trains with the recipe's config (hydra compose of
torchrl_pc/recipes/config/ddpg_siso.yaml, logger off), stopping at the first solved
evaluation, then (with --stability K) keeps training for K more evaluations and
reports the fraction of them still solved. Prints one row per run and the
median and spread per preset. ``--implementations direct torchrl`` runs every preset and
seed under both ``loss.implementation`` values, one after the other (they give the same
frames, so the wall times are a before/after of the loss's overhead). Targets (2-core
CPU): fast median <= 10 s and every seed <= 30 s; sample_efficient median <= 5,000 frames;
stability >= 0.9.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile

from pathlib import Path

from torchrl_pc.training import compose_recipe, train

sys.path.insert(0, str(Path(__file__).resolve().parent))
from provenance import write_results  # noqa: E402  (benchmarks/provenance.py)


def run(preset: str, seed: int, stability: int, max_wall: float, extra: list[str]) -> dict:
    overrides = [
        f"preset={preset}",
        f"seed={seed}",
        "logger.backend=none",
        f"eval.evals_after_solve={stability}",
        f"eval.max_wall_time_s={max_wall}",
        *extra,
    ]
    cfg = compose_recipe("ddpg_siso", overrides)
    with tempfile.TemporaryDirectory() as d:
        return train(cfg, d, progress=False)


def targets(rows: dict) -> list[list[str]]:
    """The benchmark's targets (module docstring) against the runs of the presets run."""
    out = []

    def solved(preset):
        return [r for r in rows[preset] if r["solved"]]

    if "fast" in rows:
        walls = [r["wall_time_s"] for r in solved("fast")]
        n, med = len(rows["fast"]), statistics.median(walls) if walls else float("inf")
        worst = max(walls) if len(walls) == n else float("inf")
        out.append(["`fast`: median wall time to solved <= 10 s", f"{med:.1f} s",
                    "met" if med <= 10 else "not met"])  # fmt: skip
        out.append(["`fast`: every seed solved within 30 s", f"max {worst:.1f} s",
                    "met" if worst <= 30 else "not met"])  # fmt: skip
    if "sample_efficient" in rows:
        frames = [r["frames"] for r in solved("sample_efficient")]
        med = statistics.median(frames) if frames else float("inf")
        out.append(["`sample_efficient`: median frames to solved <= 5,000", f"{med:,.0f}",
                    "met" if med <= 5000 else "not met"])  # fmt: skip
    for preset in rows:
        stabs = [r["stability"] for r in solved(preset) if r["stability"] is not None]
        if stabs:
            mean = statistics.mean(stabs)
            out.append([f"stability after the first solve >= 0.9 (`{preset}`)", f"{mean:.2f}",
                        "met" if mean >= 0.9 else "not met"])  # fmt: skip
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    parser.add_argument("--presets", nargs="+", default=["fast", "sample_efficient"])
    parser.add_argument(
        "--stability",
        type=int,
        default=20,
        help="evaluations after the first solve (0: stop at the first solve)",
    )
    parser.add_argument("--max-wall", type=float, default=120.0, help="per-run wall budget (s)")
    parser.add_argument("--set", nargs="*", default=[], help="extra hydra overrides")
    parser.add_argument(
        "--implementations", nargs="+", default=[], choices=["direct", "torchrl"],
        help="loss.implementation values to run side by side (default: the config's)",
    )  # fmt: skip
    parser.add_argument("--results", type=Path, help="write a results file (docs/results/)")
    args = parser.parse_args()
    variants = [(p, i) for p in args.presets for i in (args.implementations or [None])]

    print(
        f"{'preset':<17} {'seed':>4} {'solved':>6} {'wall s':>8} {'frames':>8} {'updates':>8} "
        f"{'stability':>9}"
    )
    rows, table = {}, []
    for seed in args.seeds:
        for preset, impl in variants:
            label = preset if impl is None else f"{preset}/{impl}"
            extra = [*args.set, *([] if impl is None else [f"loss.implementation={impl}"])]
            s = run(preset, seed, args.stability, args.max_wall, extra)
            stab = "-" if s["stability"] is None else f"{s['stability']:.2f}"
            print(
                f"{label:<17} {seed:>4} {str(s['solved']):>6} {s['wall_time_s']:>8.1f} "
                f"{s['frames']:>8} {s['updates']:>8} {stab:>9}",
                flush=True,
            )
            rows.setdefault(label, []).append(s)
            table.append([label, seed, s["solved"], f"{s['wall_time_s']:.1f}", s["frames"],
                          s["updates"], stab])  # fmt: skip
    print()
    print(
        f"{'preset':<17} {'solved':>7} {'median s':>9} {'min-max s':>12} {'median frames':>14} "
        f"{'min-max frames':>16} {'stability':>9}"
    )
    summary = []
    for preset, runs in rows.items():
        ok = [r for r in runs if r["solved"]]
        walls = [r["wall_time_s"] for r in ok] or [float("nan")]
        frames = [r["frames"] for r in ok] or [float("nan")]
        stabs = [r["stability"] for r in ok if r["stability"] is not None]
        stab = f"{statistics.mean(stabs):.2f}" if stabs else "-"
        print(
            f"{preset:<17} {len(ok)}/{len(runs):<5} {statistics.median(walls):>9.1f} "
            f"{min(walls):>5.1f}-{max(walls):<6.1f} {statistics.median(frames):>14.0f} "
            f"{min(frames):>7.0f}-{max(frames):<8.0f} {stab:>9}"
        )
        summary.append([preset, f"{len(ok)}/{len(runs)}", f"{statistics.median(walls):.1f}",
                        f"{min(walls):.1f}-{max(walls):.1f}", f"{statistics.median(frames):.0f}",
                        f"{min(frames):.0f}-{max(frames):.0f}", stab])  # fmt: skip
    sys.stdout.flush()
    if args.results is not None:
        head = ["preset", "seed", "solved", "wall s", "frames", "updates", "stability"]
        tables = {
            "runs": {"columns": head, "rows": table},
            "summary": {
                "columns": ["preset", "solved", "median s", "min-max s", "median frames",
                            "min-max frames", "stability"],
                "rows": summary,
            },
        }  # fmt: skip
        if targets(rows):
            tables["targets"] = {"columns": ["target", "measured", ""], "rows": targets(rows)}
        write_results(args.results, "time_to_solve.py", tables)
        print(f"results: {args.results}")


if __name__ == "__main__":
    main()
