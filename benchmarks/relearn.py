"""Online re-learning after the journal's plant change (gain x2), in plant time.

Run:  python benchmarks/relearn.py [--seeds 0 1 2] [--probe-frames 32] [--noise 0.01]
      [--model-free] [--figure docs/figures/relearn.png] [--results docs/results/relearn.json]

For each seed: train the paper machine with the recipe defaults (`fast`), double the
plant's gain, then re-learn with one plant, where every frame is one plant second:

- model-based (`relearn.model_based=true`): probes of `--probe-frames` plant seconds,
  an ARX model fitted to them, training on 64 copies of the model, a check on the plant;
- with `--noise V`: the same with output noise of variance V on the plant (the probes
  see it; the model is fitted to noisy outputs);
- with `--model-free`: training on the one plant itself from the trained policy
  (16 frames, 16 updates per batch) and a fresh agent on the one plant, the rows of the
  earlier table of docs/benchmarks/relearn.md, each capped at `--max-frames` plant seconds.

Prints a table of the plant seconds until the criterion holds again on the changed
plant (and the compute spent), and with `--figure` plots output, input and the
criterion's IAE through the change for the first seed; ``--results`` writes the table to a
results file for the docs page (``tools/results_pages.py``).
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

from torchrl_pc.evaluation.criterion import criterion_for
from torchrl_pc.evaluation.report import deployed_controller
from torchrl_pc.training import compose_recipe, load_policy, make_plant_from_config, train
from torchrl_pc.training.config import make_config
from torchrl_pc.training.relearn import relearn

sys.path.insert(0, str(Path(__file__).resolve().parent))
from provenance import write_results  # noqa: E402  (benchmarks/provenance.py)

CHANGE = "plant.gain_scale=2"


def compose_cfg(*overrides: str):
    return compose_recipe("ddpg_siso", ["logger.backend=none", *overrides])


def model_based(base: Path, seed: int, probe: int, noise: float, out: Path) -> dict:
    cfg = compose_cfg(
        CHANGE,
        f"seed={seed}",
        f"init_from={base}",
        "relearn.model_based=true",
        f"relearn.probe_frames={probe}",
        "agent.sigma_init=0.02",
        f"env.output_noise_var={noise}",
        "collector.total_frames=30720",
    )
    t0 = time.perf_counter()
    s = relearn(make_config(cfg), out)
    return {
        "solved": s["solved"],
        "plant_s": s["plant_seconds"],
        "wall_s": time.perf_counter() - t0,
        "rounds": len(s["rounds"]),
    }


def model_free(base: Path | None, seed: int, max_frames: int, out: Path) -> dict:
    start = [f"init_from={base}", "collector.init_random_frames=0"] if base else []
    cfg = compose_cfg(
        CHANGE,
        f"seed={seed}",
        *start,
        "env.num_envs=1",
        "collector.frames_per_batch=16",
        "collector.updates_per_batch=16",
        "eval.every_frames=64",
        f"collector.total_frames={max_frames}",
    )
    t0 = time.perf_counter()
    s = train(cfg, out, progress=False)
    return {
        "solved": s["solved"],
        "plant_s": float(s["frames"]),
        "wall_s": time.perf_counter() - t0,
        "rounds": None,
    }


def figure(base: Path, run: Path, path: Path) -> None:
    """Output and input on the one plant through the change, and the criterion's IAE."""
    import matplotlib.pyplot as plt
    import torch

    info = json.loads((run / "relearn.json").read_text())
    old_plant = make_plant_from_config({"name": "paper_machine"})
    new_plant = make_plant_from_config({"name": "paper_machine", "gain_scale": 2.0})
    crit_new = criterion_for(new_plant)
    # the trained policy, and the re-learned run's deployed controller (inside its trim,
    # anti-windup on its model, as the re-learning's check judged it)
    old, new = load_policy(base), deployed_controller(run)
    trim = info.get("trim")
    y_set = [4.0, 8.0, 2.0]  # a setpoint sequence, 60 s each

    def closed_loop(policy, plant, y0, steps_each):
        """Setpoint changes every ``steps_each`` s from output ``y0`` (the paper machine's
        state is its output, so segments join exactly)."""
        from torchrl_pc.envs import ProcessControlEnv
        from torchrl_pc.evaluation.criterion import run_episodes

        env = ProcessControlEnv(plant, batch_size=[1], settle_steps=0, max_steps=steps_each)
        ys, us = [], []
        for sp in y_set:
            traj = run_episodes(
                policy, env, y0=torch.tensor([[y0]]), y_set=torch.tensor([[sp]]), steps=steps_each
            )
            ys += traj["y"][0, 1:, 0].tolist()
            us += traj["u"][0, :, 0].tolist()
            y0 = ys[-1]
        return ys, us

    fig, ax = plt.subplots(3, 1, figsize=(10, 8), sharex=False)
    ys0, us0 = closed_loop(old, old_plant, 0.0, 60)
    ys1, us1 = closed_loop(old, new_plant, ys0[-1], 60)
    ys2, us2 = closed_loop(new, new_plant, ys1[-1], 60)
    t = range(len(ys0) + len(ys1) + len(ys2))
    ax[0].plot(t, ys0 + ys1 + ys2, label="y")
    ax[0].step(t, [s for s in y_set for _ in range(60)] * 3, "k--", lw=0.8, label="y_set")
    ax[1].plot(t, us0 + us1 + us2, color="C1", label="u")
    ax[0].set_ylabel(old_plant.y_labels[0])  # the catalogue's quantity and unit
    ax[1].set_ylabel(old_plant.u_labels[0])
    for a in ax[:2]:
        a.axvline(len(ys0), color="r", lw=1, label="gain x2")
        relearned = "re-learned" if trim is None else "re-learned\n(inside its trim)"
        a.axvline(len(ys0) + len(ys1), color="g", lw=1, label=relearned)
        a.legend(loc="upper left", bbox_to_anchor=(1.0, 1.0), fontsize=8)  # off the data
    ax[0].set_title(
        "trained policy on the paper machine | gain x2 (red) | re-learned policy (green)"
    )
    ax[1].set_xlabel("time [s] (the middle segment: the old policy on the changed plant)")
    pts = [(0.0, crit_new.evaluate(old, new_plant)["summary"]["mean_iae"])]
    pts += [(r["plant_seconds"], r["check"]["mean_iae"]) for r in info["rounds"]]
    ax[2].plot(*zip(*pts, strict=True), "o-")
    ax[2].set_yscale("log")
    ax[2].set_xlabel("plant time of re-learning data (probes) [s]")
    ax[2].set_ylabel("criterion IAE on the changed plant [-]")
    fig.tight_layout()
    fig.savefig(path, dpi=90)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--probe-frames", type=int, default=32)
    parser.add_argument("--noise", type=float, nargs="*", default=[], help="output noise variances")
    parser.add_argument("--model-free", action="store_true")
    parser.add_argument("--max-frames", type=int, default=8192)
    parser.add_argument("--figure", type=Path, default=None)
    parser.add_argument("--results", type=Path, help="write a results file (docs/results/)")
    args = parser.parse_args()
    rows: dict[str, list[dict]] = {}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        for seed in args.seeds:
            base = tmp / f"base{seed}"
            s = train(compose_cfg(f"seed={seed}"), base, progress=False)
            if not s["solved"]:
                print(f"seed {seed}: the base run did not solve; skipped", file=sys.stderr)
                continue
            runs = {
                f"model-based, {args.probe_frames}-s probes": (
                    model_based,
                    (base, seed, args.probe_frames, 0.0),
                )
            }
            for v in args.noise:
                runs[f"model-based, output noise {v:g}"] = (
                    model_based,
                    (base, seed, args.probe_frames, v),
                )
            if args.model_free:
                runs["model-free, from the trained policy"] = (
                    model_free,
                    (base, seed, args.max_frames),
                )
                runs["model-free, fresh agent"] = (model_free, (None, seed, args.max_frames))
            for name, (fn, a) in runs.items():
                out = tmp / f"{name.replace(' ', '_').replace(',', '')}_{seed}"
                r = fn(*a, out)
                rows.setdefault(name, []).append(r)
                print(
                    f"{name:<38} seed {seed}: solved {r['solved']}, {r['plant_s']:.0f} plant s, "
                    f"{r['wall_s']:.0f} s compute"
                    + (f", {r['rounds']} rounds" if r["rounds"] else "")
                )
                if args.figure and seed == args.seeds[0] and name.startswith("model-based, "):
                    if "noise" not in name:
                        figure(base, out, args.figure)
    columns = ["re-learning, one plant, gain x2", "seeds solved",
               f"plant s to the criterion (seeds {', '.join(map(str, args.seeds))})",
               "median", "compute s (median)"]  # fmt: skip
    table = []
    for name, rs in rows.items():
        ok = [r["plant_s"] for r in rs if r["solved"]]
        per = ", ".join(
            f"{r['plant_s']:.0f}" if r["solved"] else f">{r['plant_s']:.0f}" for r in rs
        )
        med = f"{statistics.median(ok):.0f}" if ok else "-"
        table.append([name, f"{len(ok)}/{len(rs)}", per, med,
                      f"{statistics.median(r['wall_s'] for r in rs):.0f}"])  # fmt: skip
    print("\n| " + " | ".join(columns) + " |\n" + "|---" * len(columns) + "|")
    for row in table:
        print("| " + " | ".join(row) + " |")
    if args.results is not None:
        tables = {"relearn": {"columns": columns, "rows": table}}
        write_results(args.results, "relearn.py", tables, data=rows)
        print(f"results: {args.results}")


if __name__ == "__main__":
    main()
