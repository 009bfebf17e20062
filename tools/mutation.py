"""Kill rate per module of the last ``mutmut run`` (``make mutation`` runs both).

Reads the verdicts mutmut leaves beside each mutated file (``mutants/**/*.py.meta``) and
prints, per module docs/testing.md reports (``envs/rewards.py``, ``evaluation/metrics.py``,
``evaluation/criterion.py``, ``agents/``, ``baselines/``) and per file: mutants, killed
(a test failed, or the mutant timed out), survived, and not covered by any selected
test. "Not covered" counts against the rate. Lists every mutant that was not killed
(``mutmut show <name>`` prints its diff) and exits 1 when a module is under the target.

Run:  python tools/mutation.py [--target 0.9] [--survivors] [--recheck] [--results FILE]

``--results`` writes the kill rates and every mutant not killed (with why) as a results
file (``benchmarks/provenance.py``) for ``docs/testing.md`` and
``docs/mutation_survivors.md`` (``tools/results_pages.py``); it measures the mutated
modules, the tests mutmut selects and its configuration (``pyproject.toml``).

``--recheck`` first runs every mutant not killed once more, one at a time (``mutmut run
--max-children 1 <names>``): in the parallel run a few mutants that a selected test
kills when run alone come back as survivors, so ``make mutation`` reports the verdicts
after this second, sequential pass.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import re
import subprocess
import sys
from collections import defaultdict
from pathlib import Path

from mutmut.mutation.diff_apply import get_diff_for_mutant
from mutmut.stats import status_by_exit_code

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))
from provenance import write_results  # noqa: E402  (benchmarks/provenance.py)

#: The modules the mutation target applies to, each a file or a package folder.
MODULES = (
    "torchrl_pc/envs/rewards.py",
    "torchrl_pc/evaluation/metrics.py",
    "torchrl_pc/evaluation/criterion.py",
    "torchrl_pc/agents/",
    "torchrl_pc/baselines/",
)
KILLED = {"killed", "timeout"}
#: Why a surviving mutant is equivalent (no input can tell it from the original), by the
#: shape of its diff: (pattern on the mutated line, reason). Anything else is "left".
EQUIVALENT = (
    (
        r"\((all|any|amax|mean|sum|max)\(\+1|shape\[\+1\]|\.(all|any|amax|mean|max)\(\+1",
        "dimension +1 for -1 on a 2-D tensor: the same axis",
    ),
    (
        r"dtype=None|as_tensor\([^,]+, \)|tensor\([^,]+, \)|\.to\(None\)",
        "dtype dropped where the value already has it",
    ),
    (r"device=None|arange\(t_len \+ 1, \)", "device dropped: CPU either way"),
    (r"strict=(False|None)|zip\([^)]*, \)", "zip strict: the lists have one length"),
    (
        r"verbose=|polishing=|max_iter=|format=|raise_error=|status_val not in",
        "OSQP setting that does not change a converged solution",
    ),
    (r"steps = 20001|set_to_none=", "loop cap / gradient zeroing: the same result"),
    (r"siso = |if \(siso\)", "the SISO shortcut: both branches compute the same"),
)


def verdicts(mutants: Path) -> dict[str, dict[str, str]]:
    """File (relative to the project) -> mutant name -> mutmut's status."""
    out: dict[str, dict[str, str]] = {}
    for meta in sorted(mutants.rglob("*.py.meta")):
        rel = meta.relative_to(mutants).as_posix()[: -len(".meta")]
        codes = json.loads(meta.read_text())["exit_code_by_key"]
        out[rel] = {k: status_by_exit_code.get(c, f"exit {c}") for k, c in codes.items()}
    return out


def _classify(name: str, path: str) -> tuple[str, str]:
    """The mutated line of mutant ``name`` of the file ``path`` (its diff, as ``mutmut show``
    prints it, read in this process: a ``mutmut show`` each costs a second) and why it
    survives."""
    with contextlib.chdir(ROOT):  # mutmut reads mutants/ from the working directory
        diff = get_diff_for_mutant(name, path=path)
    added = [ln[1:].strip() for ln in diff.splitlines() if ln.startswith("+ ")]
    line = added[0] if added else "(a line removed)"
    for pattern, why in EQUIVALENT:
        if any(re.search(pattern, a) for a in added):
            return line, f"equivalent, {why}"
    return line, "left"


def _selected_tests() -> list[str]:
    """mutmut's test selection (``pyproject.toml`` ``[tool.mutmut]``)."""
    import tomllib

    conf = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["mutmut"]
    return list(conf["pytest_add_cli_args_test_selection"])


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--target", type=float, default=0.9)
    ap.add_argument("--survivors", action="store_true", help="list every mutant not killed")
    ap.add_argument("--recheck", action="store_true", help="rerun the survivors one by one")
    ap.add_argument("--results", type=Path, help="write a results file (docs/results/)")
    args = ap.parse_args()
    found = verdicts(ROOT / "mutants")
    if args.recheck and found:
        names = [k for per in found.values() for k, s in per.items() if s not in KILLED]
        subprocess.run(
            [sys.executable, "-m", "mutmut", "run", "--max-children", "1", *names],
            cwd=ROOT,
            stdout=subprocess.DEVNULL,
            check=False,
        )
        found = verdicts(ROOT / "mutants")
    if not found:
        print("no mutmut results under mutants/: run `make mutation`", file=sys.stderr)
        return 2
    if any(s in ("not checked", None) for v in found.values() for s in v.values()):
        print("some mutants are not checked yet: the run did not finish", file=sys.stderr)
    groups: dict[str, dict[str, str]] = defaultdict(dict)
    for path, per in found.items():
        for module in MODULES:
            if path == module or (module.endswith("/") and path.startswith(module)):
                groups[module].update(per)
    failed, rates = [], []
    head = ("mutants", "killed", "survived", "no test", "rate")
    print(f"{'module':40s} " + " ".join(f"{h:>8s}" for h in head))
    listing = [(m, groups[m], True) for m in MODULES]
    listing += [(p, per, False) for p, per in sorted(found.items()) if p not in MODULES]
    for name, per, is_module in listing:
        statuses = list(per.values())
        n = len(statuses)
        killed = sum(s in KILLED for s in statuses)
        rate = killed / n if n else float("nan")
        line = (
            f"{name:40s} {n:8d} {killed:8d} {statuses.count('survived'):8d} "
            f"{statuses.count('no tests'):8d} {rate:8.1%}"
        )
        print(line)
        if is_module:
            rates.append([f"`{name.removeprefix('torchrl_pc/')}`", n, killed, n - killed,
                          f"{rate:.1%}"])  # fmt: skip
            if not rate >= args.target:
                failed.append(name)
        if name == MODULES[-1]:
            print("-" * 82)
    survivors = []
    if args.survivors or args.results:
        for path, per in found.items():
            for k, s in per.items():
                if s not in KILLED:
                    line, why = _classify(k, path)
                    survivors.append([s, f"`{k}`", why, f"`{line}`"])
    if args.survivors:
        print("\nnot killed (status, mutant, why, the mutated line):")
        for s, k, why, line in survivors:
            print(f"  {s:9s} {k.strip('`')}\n      {why}: {line.strip('`')}")
    if args.results:
        verdict = "every module meets it" if not failed else "not met: " + ", ".join(failed)
        equivalent = sum(r[2].startswith("equivalent") for r in survivors)
        tables = {
            "rates": {
                "columns": ["module", "mutants", "killed", "not killed", "kill rate"],
                "rows": rates,
                "notes": [
                    "killed: a selected test failed or the mutant timed out, after a second, "
                    "sequential pass over the parallel run's survivors; a mutant no test "
                    "covers counts as not killed",
                    f"target: {args.target:.0%} per module: {verdict}",
                ],
            },
            "survivors": {
                "columns": ["status", "mutant", "why", "the mutated line"],
                "rows": survivors,
                "notes": [
                    f"{len(survivors)} not killed, {equivalent} of them equivalent by the "
                    "shape of their diff (tools/mutation.py EQUIVALENT); "
                    "`python -m mutmut show <mutant>` prints a diff",
                ],
            },
        }
        selection = [a for a in _selected_tests() if a.startswith("tests/")]
        measures = [*MODULES, *selection, "pyproject.toml", "tools/mutation.py"]
        write_results(args.results, "", tables, command="make mutation", measures=measures)
    if failed:
        print(f"\nunder the {args.target:.0%} target: {', '.join(failed)}")
        return 1
    print(f"\nevery module at or above the {args.target:.0%} target")
    return 0


if __name__ == "__main__":
    sys.exit(main())
