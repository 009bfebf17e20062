"""Soak: a long MIMO training run with evaluations and periodic checkpoints; memory and
checkpoints watched from outside.

Run:  python benchmarks/soak.py [--minutes 30] [--every 60] [--out runs/soak]
      [--results docs/results/soak.json]

Starts ``recipes/ddpg_mimo.py`` (no stop at the solve, a wall budget of ``--minutes``,
a checkpoint every ``--every`` seconds) as a subprocess, and every ``--every`` seconds
records the trainee's resident memory (``VmRSS`` from ``/proc``), the frames of its
latest checkpoint, and whether that checkpoint loads (``weights_only=True``). Prints one
row per sample and a verdict: memory growth from the first sample taken with the replay
buffer full to the last (target: under 5 %, no leak), every checkpoint loadable; with
``--results``, the verdict and the samples as a results file for ``docs/benchmarks/soak.md``
(``tools/results_pages.py``). Linux only (reads ``/proc``).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

from torchrl_pc.training import load_checkpoint

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))
from provenance import write_results  # noqa: E402  (benchmarks/provenance.py)


def rss_mb(pid: int) -> float | None:
    """Resident memory of ``pid`` in MB; ``None`` once it has exited.

    A process that has exited but is not yet reaped (a zombie) has a ``/proc`` entry
    without a ``VmRSS`` line, so the trainee ending between ``poll()`` and this read
    is an end, not an error.
    """
    try:
        status = Path(f"/proc/{pid}/status").read_text()
    except FileNotFoundError:
        return None
    for line in status.splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return None


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=30.0)
    parser.add_argument("--every", type=float, default=60.0, help="seconds between samples")
    parser.add_argument("--out", default="runs/soak")
    parser.add_argument("--replay-size", type=int, default=100_000)
    parser.add_argument("--results", type=Path, help="write a results file (docs/results/)")
    args = parser.parse_args()
    out = Path(args.out)
    if (out / "checkpoint.pt").exists():  # a run directory is never overwritten
        raise SystemExit(f"--out {out} holds a run already: give a new --out")
    budget = args.minutes * 60
    cmd = [
        sys.executable,
        str(ROOT / "recipes" / "ddpg_mimo.py"),
        f"run_dir={out}",
        "logger.backend=none",
        "eval.stop_when_solved=false",
        f"eval.max_wall_time_s={budget}",
        "collector.total_frames=1000000000",
        f"replay.size={args.replay_size}",
        f"checkpoint.every_s={args.every}",
    ]
    out.mkdir(parents=True, exist_ok=True)
    log = open(out / "soak_trainee.log", "w")  # a file, not a pipe: tqdm would fill a pipe
    proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, env=os.environ)
    print(f"soak: {' '.join(cmd[1:])}")
    print(f"{'min':>6} {'rss MB':>8} {'ck frames':>10} {'buffer full':>11} {'ck loads':>8}")
    rows, t0 = [], time.time()
    while proc.poll() is None:
        time.sleep(args.every)
        mem = rss_mb(proc.pid)
        if mem is None or proc.poll() is not None:
            break
        frames, loads = None, None
        if (out / "checkpoint.pt").exists():
            try:
                frames = load_checkpoint(out)["counters"]["frames"]
                loads = True
            except ValueError:
                loads = False
        full = frames is not None and frames >= args.replay_size
        rows.append((time.time() - t0, mem, frames, full, loads))
        print(f"{rows[-1][0] / 60:6.1f} {mem:8.1f} {frames or 0:10d} {full!s:>11} {loads!s:>8}")
    proc.wait()  # reaps it: the loop can end on a read of an exited, unreaped trainee
    log.close()
    if proc.returncode != 0:
        tail = (out / "soak_trainee.log").read_text()[-3000:]
        raise SystemExit(f"trainee failed ({proc.returncode}):\n{tail}")
    full_rows = [r for r in rows if r[3]]
    memory = "-"
    if len(full_rows) >= 2:
        first, last = full_rows[0][1], full_rows[-1][1]
        growth = (last - first) / first
        span = (full_rows[-1][0] - full_rows[0][0]) / 60
        memory = f"{first:.1f} -> {last:.1f} MB ({100 * growth:+.1f} % over {span:.0f} min)"
        print(
            f"resident memory with the buffer full: {memory}; "
            f"target < +5 %: {'met' if growth < 0.05 else 'NOT met'}"
        )
    checked = [r[4] for r in rows if r[4] is not None]
    print(f"every checkpoint loadable: {all(checked)}")
    final = load_checkpoint(out)["counters"]
    print(f"final checkpoint: {final['frames']} frames, {final['updates']} updates")
    if args.results is not None:
        verdict = [[f"the column recipe, {args.minutes:g} min", f"{final['frames']:,}",
                    memory, f"{sum(checked)} of {len(checked)}"]]  # fmt: skip
        samples = [[f"{t / 60:.1f}", f"{mem:.1f}", f"{frames or 0:,}", full, ok]
                   for t, mem, frames, full, ok in rows]  # fmt: skip
        tables = {
            "soak": {
                "columns": ["run", "frames", "resident memory, buffer full -> end",
                            "checkpoints loadable"],
                "rows": verdict,
                "notes": [f"A checkpoint every {args.every:g} s, memory sampled as often; "
                          f"replay buffer of {args.replay_size:,}; target: memory growth "
                          "under 5 % with the buffer full, every checkpoint loadable."],
            },
            "samples": {
                "columns": ["min", "resident MB", "checkpoint frames", "buffer full",
                            "checkpoint loads"],
                "rows": samples,
            },
        }  # fmt: skip
        measures = ["torchrl_pc", "benchmarks/soak.py", "recipes"]
        write_results(args.results, "soak.py", tables, measures=measures)
        print(f"results: {args.results}")


if __name__ == "__main__":
    main()
