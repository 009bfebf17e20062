"""Where a training run's time goes: phases timed, then profiled with cProfile.

Run:  python benchmarks/profile_training.py [--frames 16384] [--seed 0] [--top 25]
      [--set key=value ...] [--results docs/results/profile_training.json]

Builds a :class:`~torchrl_pc.training.run.TrainingRun` of the recipe defaults (paper
machine) and drives its phases as :func:`torchrl_pc.training.loop.train` does (collect,
update, evaluate, checkpoint, finish with the export), for ``--frames`` frames without
stopping at the first solve. Two passes of the same run (same seed):

1. wall time per phase (no profiler attached), as shares of the total;
2. the same under cProfile: the functions with the most own time (``tottime``), which
   say which layer (torch kernels, tensordict, TorchRL, this project) the time is in.

``--results`` writes both (the phases and the ``--top`` functions) to a results file for
the docs page (``tools/results_pages.py``).
"""

from __future__ import annotations

import argparse
import cProfile
import io
import pstats
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path

import torch

from torchrl_pc.training import compose_recipe
from torchrl_pc.training.config import make_config
from torchrl_pc.training.run import TrainingRun

sys.path.insert(0, str(Path(__file__).resolve().parent))
from provenance import write_results  # noqa: E402  (benchmarks/provenance.py)


def drive(cfg, run_dir: Path) -> dict[str, float]:
    """One run, phase by phase; returns seconds per phase."""
    spent: dict[str, float] = defaultdict(float)

    def timed(name, fn, *a):
        t0 = time.perf_counter()
        out = fn(*a)
        spent[name] += time.perf_counter() - t0
        return out

    t0 = time.perf_counter()
    run = TrainingRun(cfg, run_dir)
    spent["build (incl. random prefill)"] += time.perf_counter() - t0
    checkpointer = run.hooks.by_name["checkpointer"]
    try:
        while run.frames < cfg.collector.total_frames:
            timed("collect", run.collect)
            timed("update", run.update, cfg.collector.updates_per_batch)
            if run.eval_due:
                timed("evaluate", run.evaluate)
            if checkpointer.due(run):
                timed("checkpoint", run.checkpoint)
        timed("checkpoint", run.checkpoint)
    finally:
        run.close()
    timed("finish (export, final evaluation, figure)", run.finish, "total_frames")
    return dict(spent)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=16384)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--top", type=int, default=25)
    parser.add_argument("--set", nargs="*", default=[], help="extra hydra overrides")
    parser.add_argument("--results", type=Path, help="write a results file (docs/results/)")
    args = parser.parse_args()
    composed = compose_recipe("ddpg_siso", [
        "logger.backend=none", f"seed={args.seed}", f"collector.total_frames={args.frames}",
        "eval.stop_when_solved=false", *args.set,
    ])  # fmt: skip
    cfg = make_config(composed)
    print(
        f"torch {torch.__version__}, threads {torch.get_num_threads()}, {args.frames} frames, "
        f"{cfg.collector.updates_per_batch} updates per {cfg.collector.frames_per_batch} frames"
    )
    with tempfile.TemporaryDirectory() as d:
        spent = drive(cfg, Path(d) / "plain")
        total = sum(spent.values())
        phases = [[name, f"{s:.2f}", f"{100 * s / total:.0f} %"]
                  for name, s in sorted(spent.items(), key=lambda kv: -kv[1])]  # fmt: skip
        phases.append(["total", f"{total:.2f}", ""])
        print("\n| phase | s | share |\n|---|---|---|")
        for row in phases:
            print("| " + " | ".join(row) + " |")
        n_upd = cfg.collector.updates_per_batch * (args.frames // cfg.collector.frames_per_batch)
        per = (
            f"per update: {1e3 * spent['update'] / n_upd:.2f} ms; per collected frame: "
            f"{1e6 * spent['collect'] / args.frames:.1f} us"
        )
        print(f"\n{per}")
        prof = cProfile.Profile()
        prof.enable()
        drive(cfg, Path(d) / "profiled")
        prof.disable()
    stats = pstats.Stats(prof).sort_stats("tottime")
    buf = io.StringIO()
    pstats.Stats(prof, stream=buf).sort_stats("tottime").print_stats(args.top)
    print("\ncProfile, by own time (tottime):")
    print("\n".join(buf.getvalue().splitlines()[4:]))
    if args.results is not None:
        top = sorted(stats.get_stats_profile().func_profiles.items(),
                     key=lambda kv: -kv[1].tottime)[: args.top]  # fmt: skip
        tables = {
            "phases": {
                "columns": ["phase", "s", "share"],
                "rows": phases,
                "notes": [f"{args.frames:,} frames, {torch.get_num_threads()} threads. {per}."],
            },
            "profile": {
                "columns": ["function", "calls", "own s", "cumulative s"],
                "rows": [[f"`{name}` ({Path(f.file_name).name}:{f.line_number})", f.ncalls,
                          f"{f.tottime:.3f}", f"{f.cumtime:.3f}"] for name, f in top],
            },
        }  # fmt: skip
        write_results(args.results, "profile_training.py", tables)
        print(f"results: {args.results}")


if __name__ == "__main__":
    main()
