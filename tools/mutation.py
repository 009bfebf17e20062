"""Kill rate per module of the last ``mutmut run`` (``make mutation`` runs both).

Reads the verdicts mutmut leaves beside each mutated file (``mutants/**/*.py.meta``) and
prints, per module the README reports (``envs/rewards.py``, ``evaluation/metrics.py``,
``evaluation/criterion.py``, ``agents/``, ``baselines/``) and per file: mutants, killed
(a test failed, or the mutant timed out), survived, and not covered by any selected
test. "Not covered" counts against the rate. Lists every mutant that was not killed
(``mutmut show <name>`` prints its diff) and exits 1 when a module is under the target.

Run:  python tools/mutation.py [--target 0.9] [--survivors]
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import defaultdict
from pathlib import Path

from mutmut.stats import status_by_exit_code

ROOT = Path(__file__).resolve().parents[1]
#: The modules the mutation target applies to, each a file or a package folder.
MODULES = (
    "torchrl_pc/envs/rewards.py",
    "torchrl_pc/evaluation/metrics.py",
    "torchrl_pc/evaluation/criterion.py",
    "torchrl_pc/agents/",
    "torchrl_pc/baselines/",
)
KILLED = {"killed", "timeout"}


def verdicts(mutants: Path) -> dict[str, dict[str, str]]:
    """File (relative to the project) -> mutant name -> mutmut's status."""
    out: dict[str, dict[str, str]] = {}
    for meta in sorted(mutants.rglob("*.py.meta")):
        rel = meta.relative_to(mutants).as_posix()[: -len(".meta")]
        codes = json.loads(meta.read_text())["exit_code_by_key"]
        out[rel] = {k: status_by_exit_code.get(c, f"exit {c}") for k, c in codes.items()}
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--target", type=float, default=0.9)
    ap.add_argument("--survivors", action="store_true", help="list every mutant not killed")
    args = ap.parse_args()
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
    failed = []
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
        if is_module and not rate >= args.target:
            failed.append(name)
        if name == MODULES[-1]:
            print("-" * 82)
    if args.survivors:
        print("\nnot killed:")
        for per in found.values():
            for k, s in per.items():
                if s not in KILLED:
                    print(f"  {s:9s} {k}")
    if failed:
        print(f"\nunder the {args.target:.0%} target: {', '.join(failed)}")
        return 1
    print(f"\nevery module at or above the {args.target:.0%} target")
    return 0


if __name__ == "__main__":
    sys.exit(main())
