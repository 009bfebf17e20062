"""How long CI takes: `bash .ci/run` on a fresh clone of HEAD, timed, its tests counted.

Run:  python benchmarks/ci_time.py [--results docs/results/ci_time.json]

Clones the checkout's HEAD into a temporary folder (so nothing of this working tree, its
virtual environment included, is used), runs ``bash .ci/run`` there (``make test``: the
venv built from the project's files, the tests on every core; the docs site; the wheel
check), and reports the exit status, the pytest summary (passed, failed, skipped, the
minutes of the test run) and the minutes of the whole CI; where CI passed, it then times
``make test-fast`` in the same clone (the venv is built by then). Run it with nothing else
on the machine: the suite runs on every core. With ``--results`` the run is added to the
log of earlier runs in that results file (one row per run, each with the commit it
cloned), so the page shows how the suite's time moved. The architecture issue's targets:
``make test`` within 8 minutes on a fresh 2-core machine, ``make test-fast`` under 2.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
import time
from datetime import date
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))
from provenance import commit, stamp, write_results  # noqa: E402  (benchmarks/provenance.py)

SUMMARY = re.compile(r"(?P<passed>\d+) passed(?:, (?P<skipped>\d+) skipped)?.* in (?P<s>[\d.]+)s")
FAILED = re.compile(r"(?P<failed>\d+) failed")
DURATION = re.compile(r"^(?P<s>[\d.]+)s (?P<phase>setup|call|teardown) +(?P<test>\S.*)$")
COLUMNS = ["commit", "date", "exit status", "tests passed", "failed", "skipped", "tests min",
           "CI min", "test-fast min"]  # fmt: skip
TARGET_MIN, FAST_TARGET_MIN = 8.0, 2.0
SLOWEST = 25  # the test phases the page lists one by one


def parse_summary(log: str) -> dict | None:
    """The last pytest summary line of ``log``: passed, failed, skipped, seconds (None if
    none)."""
    found = None
    for line in log.splitlines():
        m = SUMMARY.search(line)
        if m and "warnings summary" not in line:
            f = FAILED.search(line)
            found = {"passed": int(m["passed"]), "failed": int(f["failed"]) if f else 0,
                     "skipped": int(m["skipped"] or 0), "seconds": float(m["s"])}  # fmt: skip
    return found


def parse_durations(log: str) -> list[tuple[float, str, str]]:
    """``(seconds, phase, test)`` of each line of the last ``--durations`` report of
    ``log`` (pytest's slowest test phases, slowest first; empty if none)."""
    found: list[tuple[float, str, str]] = []
    for line in log.splitlines():
        if "slowest" in line and "durations" in line:
            found = []  # a later report replaces an earlier one
        elif m := DURATION.match(line.strip()):
            found.append((float(m["s"]), m["phase"], m["test"]))
    return found


def by_file(durations: list[tuple[float, str, str]]) -> list[tuple[str, float, int]]:
    """``(test file, seconds, phases)`` of ``durations`` (:func:`parse_durations`) summed
    per test file, the most seconds first: where the suite's worker-seconds go."""
    totals: dict[str, list] = {}
    for s, _, test in durations:
        t = totals.setdefault(test.split("::")[0], [0.0, 0])
        t[0] += s
        t[1] += 1
    return sorted(((f, s, k) for f, (s, k) in totals.items()), key=lambda r: (-r[1], r[0]))


def run_ci() -> tuple[str, int, float, str, dict | None]:
    """The commit cloned, and the exit status, wall seconds and output of ``bash .ci/run``
    on that fresh clone of HEAD; then, where it passed, the pytest summary of ``make
    test-fast`` in the same clone (None where CI failed or test-fast printed none)."""
    with tempfile.TemporaryDirectory(prefix="ci_time_") as tmp:
        clone = Path(tmp) / "clone"
        subprocess.run(["git", "clone", "-q", str(ROOT), str(clone)], check=True)
        head = commit(clone)
        start = time.perf_counter()
        out = subprocess.run(["bash", ".ci/run"], cwd=clone, capture_output=True, text=True)
        seconds, log = time.perf_counter() - start, out.stdout + out.stderr
        fast = None
        if out.returncode == 0:
            env = {**os.environ, "WANDB_MODE": "offline"}
            run = subprocess.run(["make", "test-fast"], cwd=clone, capture_output=True,
                                 text=True, env=env)  # fmt: skip
            fast = parse_summary(run.stdout + run.stderr) if run.returncode == 0 else None
        return head, out.returncode, seconds, log, fast


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--results", type=Path, help="add the run to this results file's log")
    args = parser.parse_args()
    cloned, rc, seconds, log, fast = run_ci()
    tests = parse_summary(log)
    row = [cloned, date.today().isoformat(), rc,
           *(["-", "-", "-", "-"] if tests is None else
             [tests["passed"], tests["failed"], tests["skipped"],
              f"{tests['seconds'] / 60:.1f}"]),
           f"{seconds / 60:.1f}",
           "-" if fast is None else f"{fast['seconds'] / 60:.1f}"]  # fmt: skip
    print("| " + " | ".join(map(str, COLUMNS)) + " |")
    print("| " + " | ".join(map(str, row)) + " |")
    if rc != 0:
        print(log[-5000:])
    if args.results is not None:
        rows = []
        if args.results.is_file():  # the log of earlier runs, each row its own commit
            rows = json.loads(args.results.read_text())["tables"]["log"]["rows"]
        rows.append(row)
        minutes = None if tests is None else tests["seconds"] / 60
        met = rc == 0 and minutes is not None and minutes <= TARGET_MIN  # a failed CI meets none
        fast_met = fast is not None and fast["seconds"] / 60 < FAST_TARGET_MIN
        verdict = (f"targets: `make test` within {TARGET_MIN:g} min on a fresh 2-core "
                   f"machine: {'met' if met else '**not met**'} in the latest run; `make "
                   f"test-fast` under {FAST_TARGET_MIN:g} min: "
                   f"{'met' if fast_met else '**not met**'}")  # fmt: skip
        notes = ["`bash .ci/run` on a fresh clone of the commit: the venv built from the "
                 "project's files, `make test` on every core, the docs site, the wheel "
                 "check; then `make test-fast` in the same clone; one row per run, the latest "
                 "last; `-`: not recorded (the runs before the column)", verdict]  # fmt: skip
        durations = parse_durations(log)
        slowest = [[f"{s:.1f}", phase, test] for s, phase, test in durations[:SLOWEST]]
        where = ["the slowest test phases of the latest run (`make test`'s `--durations`), "
                 "seconds in their worker: what to make cheaper first"]  # fmt: skip
        # what ran is the clone: its commit, and no uncommitted change of this working tree
        recorded = {**stamp("ci_time.py"), "commit": cloned, "dirty": False}
        files = by_file(durations)
        total = sum(s for _, s, _ in files)
        cores = recorded["cores"] or 1
        share = ["every test phase of 0.5 s or more in the latest run (`make test`'s "
                 "`--durations-min`), summed per test file: "
                 f"{total:.0f} worker-seconds in all, {total / 60 / cores:.1f} min if spread "
                 f"evenly over this machine's {cores} cores (the log's tests minutes hold "
                 "that, the workers' start and the end where one worker runs alone)"]  # fmt: skip
        tables = {"log": {"columns": COLUMNS, "rows": rows, "notes": notes},
                  "slowest": {"columns": ["s", "phase", "test"], "rows": slowest,
                              "notes": where},
                  "by_file": {"columns": ["s", "phases", "test file"],
                              "rows": [[f"{s:.1f}", k, f] for f, s, k in files],
                              "notes": share}}  # fmt: skip
        measures = ["torchrl_pc", "tests", "pyproject.toml", "Makefile", ".ci/run"]
        write_results(args.results, "ci_time.py", tables, measures=measures, recorded=recorded)
        print(f"results: {args.results}")
    sys.exit(rc)


if __name__ == "__main__":
    main()
