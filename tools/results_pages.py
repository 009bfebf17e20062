"""Render the measured tables of the docs pages from their results files.

A page marks a generated table with two comments; everything between them is written by
this script from the results file (``benchmarks/provenance.py`` ``write_results``), never
by hand::

    <!-- results: docs/results/model_error_fopdt.json grid -->
    ... the table, its notes and where it came from ...
    <!-- /results -->

A block may name several results files, comma-separated, whose tables share their
columns: their rows one after another (one summary row per study), each file's notes and
where it came from.

Run:  python tools/results_pages.py           # rewrite every marked block
      python tools/results_pages.py --check   # exit 1 naming each block out of date
      python tools/results_pages.py --stale   # the stale results files and their commands

**Stale.** A block says its numbers are stale when the code they measured changed after
the commit they ran on, where ``measures`` are the results file's paths (the package and
the benchmark script by default), or when they ran on uncommitted changes of those paths
(``dirty``). The numbers then stay on the page, flagged, until the command is run again.
"Changed" is decided file by file among ``git diff --name-only <commit> HEAD --
<measures>``, on what a file means rather than its text: a Python file counts as changed
when its syntax tree does, with the docstrings (the first string of a module, class or
function) left out, so a change of comments, docstrings or layout alone stales nothing; a
YAML file when what it loads to does (its comments left out); a notebook when its code
cells do (executing it in place rewrites its outputs, not its code); any other file, an
added or a deleted one, or one that does not parse, whenever it differs. Outside a git
checkout nothing is flagged.
"""

from __future__ import annotations

import argparse
import ast
import json
import os
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BLOCK = re.compile(
    r"(<!-- results: (?P<file>\S+) (?P<table>\S+) -->\n)(?P<body>.*?)(<!-- /results -->)",
    re.S,
)


def _git(*args: str) -> subprocess.CompletedProcess | None:
    try:
        return subprocess.run(["git", *args], cwd=ROOT, capture_output=True, text=True)
    except OSError:
        return None


def _has_commit(commit: str) -> bool:
    """Whether the checkout holds ``commit`` (False outside a git checkout)."""
    known = _git("cat-file", "-e", f"{commit}^{{commit}}")
    return known is not None and known.returncode == 0


def _show(rev: str, path: str) -> str | None:
    """The text of ``path`` at ``rev`` (None where it does not exist)."""
    shown = _git("show", f"{rev}:{path}")
    return None if shown is None or shown.returncode != 0 else shown.stdout


def _code_cells(text: str) -> list[str]:
    """The code cells' sources of a notebook's ``text``."""
    return ["".join(c["source"]) for c in json.loads(text)["cells"] if c["cell_type"] == "code"]


def _python_code(text: str) -> str:
    """A Python file's syntax tree without its docstrings, as text: equal for two versions
    that differ in comments, docstrings or layout only."""
    tree = ast.parse(text)
    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)):
            body = node.body
            if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant):
                if isinstance(body[0].value.value, str):
                    node.body = body[1:] or [ast.Pass()]
    return ast.dump(tree)


def _yaml_data(text: str):
    import yaml  # PyYAML, with hydra's omegaconf

    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as e:
        raise ValueError(str(e)) from e


#: How a file's meaning is read, by suffix: two versions with the same meaning measure the
#: same code.
MEANING = {".py": _python_code, ".ipynb": _code_cells, ".yaml": _yaml_data, ".yml": _yaml_data}


def file_changed(commit: str, path: str) -> bool:
    """Whether ``path`` means something else at HEAD than at ``commit`` (its text differs
    and, for a file of :data:`MEANING`, what it reads to does too)."""
    before, after = _show(commit, path), _show("HEAD", path)
    if before == after:
        return False
    meaning = MEANING.get(Path(path).suffix)
    if before is None or after is None or meaning is None:
        return True
    try:
        return meaning(before) != meaning(after)
    except (SyntaxError, ValueError, KeyError, TypeError):  # a version that does not parse
        return True


def changed_since(commit: str, paths: list[str]) -> bool | None:
    """Whether ``paths`` (files or folders) changed between ``commit`` and HEAD in what
    they mean (:func:`file_changed`; None: not a git checkout or an unknown commit)."""
    if not _has_commit(commit):
        return None
    names = _git("diff", "--name-only", commit, "HEAD", "--", *paths)
    if names is None or names.returncode != 0:
        return None
    return any(file_changed(commit, name) for name in names.stdout.splitlines())


def is_ancestor(commit: str) -> bool | None:
    """Whether ``commit`` is an ancestor of HEAD (None outside a git checkout, or in a
    shallow clone that does not hold it)."""
    head = _git("rev-parse", "HEAD")
    if head is None or head.returncode != 0:
        return None
    if not _has_commit(commit):
        shallow = _git("rev-parse", "--is-shallow-repository").stdout.strip() == "true"
        return None if shallow else False
    return _git("merge-base", "--is-ancestor", commit, "HEAD").returncode == 0


def _cell(v) -> str:
    return str(v).replace("|", "\\|")


def render(results: dict, file: str, table: str) -> str:
    """The markdown block of ``table`` of a results file (``file`` as the page names it)."""
    return render_joined([(file, results)], table)


def render_joined(sources: list[tuple[str, dict]], table: str) -> str:
    """The markdown block of ``table`` from one or more results files ``(file, results)``:
    their rows one after another under the columns they share (a block naming
    ``a.json,b.json``: one summary row per study), their notes (a note two files share,
    once) and each file's provenance."""
    tables = []
    for file, results in sources:
        if table not in results["tables"]:
            raise SystemExit(f"{file}: no table {table!r} (has {sorted(results['tables'])})")
        tables.append(results["tables"][table])
    columns = tables[0]["columns"]
    for (file, _), t in zip(sources, tables, strict=True):
        if t["columns"] != columns:
            first = sources[0][0]
            raise SystemExit(f"{file}: table {table!r} has columns {t['columns']}, "
                             f"{first} has {columns}: they cannot share a table")  # fmt: skip
    lines = ["| " + " | ".join(_cell(c) for c in columns) + " |", "|" + "---|" * len(columns)]
    lines += ["| " + " | ".join(_cell(c) for c in row) + " |" for t in tables for row in t["rows"]]
    notes = list(dict.fromkeys(n for t in tables for n in t.get("notes") or []))  # once each
    if notes:
        lines += [""] + [f"- {n}" for n in notes]
    for file, results in sources:
        lines += _provenance(results, file)
    return "\n".join(lines) + "\n"


def _provenance(results: dict, file: str) -> list[str]:
    """Where ``file``'s numbers came from, and whether the code they measured moved on."""
    p = {k: "not recorded" if v is None else v for k, v in results["provenance"].items()}
    lines = [
        "",
        f"*Generated from `{file}` by `python tools/results_pages.py`; measured with "
        f"`{p['command']}` on commit `{p['commit']}`, {p['date']}, {p['cores']} cores "
        f"({p['machine']}), torch {p['torch']}, torchrl {p.get('torchrl', '?')}.*",
    ]
    why = staleness(results)
    if why == "dirty":
        lines += ["", "**Measured on uncommitted changes** of " + _paths(results) + "."]
    elif why == "changed":
        lines += [
            "",
            f"**Stale**: {_paths(results)} changed after commit `{p['commit']}`, which "
            "these numbers measured; run the command again.",
        ]
    return lines


def staleness(results: dict) -> str | None:
    """Why a results file's numbers are stale: ``"dirty"`` (measured on uncommitted
    changes), ``"changed"`` (the code they measured changed after their commit), or None
    (fresh, or outside a git checkout)."""
    p = results["provenance"]
    if p.get("dirty") is True:
        return "dirty"
    return "changed" if changed_since(p["commit"], results["measures"]) else None


def stale_files(folder: Path | None = None) -> list[tuple[Path, dict]]:
    """``(path, results)`` of every stale results file in ``folder`` (``docs/results/``),
    in the order of their names: what to re-run to bring the pages up to date."""
    out = []
    for path in sorted((folder or ROOT / "docs" / "results").glob("*.json")):
        results = json.loads(path.read_text())
        if staleness(results) is not None:
            out.append((path, results))
    return out


def _paths(results: dict) -> str:
    return ", ".join(f"`{m}`" for m in results["measures"])


def blocks(page: Path):
    """``(file, table, body)`` of every generated block of ``page`` (``file`` may name
    several results files, comma-separated)."""
    for m in BLOCK.finditer(page.read_text()):
        yield m.group("file"), m.group("table"), m.group("body")


def _load(files: str, where: str) -> list[tuple[str, dict]]:
    """The results files a block names, read; a missing one stops with its name."""
    sources = []
    for file in files.split(","):
        if not (ROOT / file).is_file():
            raise SystemExit(f"{where}: no results file {file} (run its command)")
        sources.append((file, json.loads((ROOT / file).read_text())))
    return sources


def update(page: Path) -> bool:
    """Rewrite ``page``'s generated blocks; True when it changed."""
    text = page.read_text()

    def sub(m: re.Match) -> str:
        body = render_joined(_load(m.group("file"), page.name), m.group("table"))
        return m.group(1) + body + m.group(5)

    new = BLOCK.sub(sub, text)
    if new != text:
        page.write_text(new)
    return new != text


def pages() -> list[Path]:
    return sorted(p for p in (ROOT / "docs").rglob("*.md") if "<!-- results: " in p.read_text())


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="fail on a block out of date")
    parser.add_argument("--stale", action="store_true", help="list the stale results files")
    args = parser.parse_args()
    if args.stale:
        found = stale_files()
        for path, results in found:
            p = results["provenance"]
            print(f"{os.path.relpath(path, ROOT)}: measured on {p['commit']} ({p['date']}): "
                  f"{p['command']}")  # fmt: skip
        print(f"{len(found)} stale results files")
        return 0
    stale = []
    for page in pages():
        for file, table, body in blocks(page):
            sources = _load(file, str(page.relative_to(ROOT)))
            if args.check and body != render_joined(sources, table):
                stale.append(f"{page.relative_to(ROOT)}: {file} {table}")
        if not args.check and update(page):
            print(f"rewrote {page.relative_to(ROOT)}")
    if stale:
        print("out of date (run python tools/results_pages.py):\n  " + "\n  ".join(stale))
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
