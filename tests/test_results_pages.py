"""The measured tables of the docs are generated from results files, in sync with them,
stamped with a commit of this history, and flagged when the code they measured moved on."""

import json
import subprocess
import sys

import pytest

from conftest import ROOT

sys.path.insert(0, str(ROOT / "tools"))
import results_pages  # noqa: E402  (tools/results_pages.py)

GIT = (ROOT / ".git").exists()


def _results_files():
    return sorted((ROOT / "docs" / "results").glob("*.json"))


def test_every_generated_table_is_in_sync_with_its_results_file():
    out = subprocess.run(
        [sys.executable, str(ROOT / "tools" / "results_pages.py"), "--check"],
        capture_output=True,
        text=True,
        cwd=ROOT,
    )
    assert out.returncode == 0, out.stdout + out.stderr
    used = {
        file
        for page in results_pages.pages()
        for files, _, _ in results_pages.blocks(page)
        for file in files.split(",")
    }
    files = {f"docs/results/{p.name}" for p in _results_files()}
    assert files and used == files  # every results file is on a page, every block has one


@pytest.mark.skipif(not GIT, reason="not a git checkout: the commits cannot be checked")
@pytest.mark.parametrize("path", _results_files(), ids=lambda p: p.name)
def test_each_results_file_ran_on_a_commit_of_this_history(path):
    p = json.loads(path.read_text())["provenance"]
    ancestor = results_pages.is_ancestor(p["commit"])
    if ancestor is None:
        pytest.skip("a shallow clone without the commit the results ran on")
    assert ancestor, (path.name, p["commit"])
    for key in ("command", "date", "cores", "machine", "torch", "torchrl", "dirty"):
        assert key in p, (path.name, key)


def _fake(commit: str, measures: list[str], dirty=False) -> dict:
    return {
        "provenance": {
            "command": "python benchmarks/x.py",
            "commit": commit,
            "date": "d",
            "cores": 2,
            "machine": "m",
            "torch": "t",
            "torchrl": "r",
            "dirty": dirty,
        },  # fmt: skip
        "measures": measures,
        "tables": {"t": {"columns": ["a", "b"], "rows": [["1", "x|y"]], "notes": ["n"]}},
    }


@pytest.mark.skipif(not GIT, reason="not a git checkout: staleness is not decided")
def test_a_table_is_flagged_stale_when_the_code_it_measured_changed():
    first = subprocess.run(["git", "rev-list", "--max-parents=0", "HEAD"], cwd=ROOT,
                           capture_output=True, text=True).stdout.split()[0]  # fmt: skip
    head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True,
                          text=True).stdout.strip()  # fmt: skip
    old = results_pages.render(_fake(first, ["torchrl_pc"]), "f.json", "t")
    assert "**Stale**: `torchrl_pc` changed after commit" in old
    now = results_pages.render(_fake(head, ["torchrl_pc"]), "f.json", "t")
    assert "Stale" not in now and "| 1 | x\\|y |" in now and "- n" in now
    dirty = results_pages.render(_fake(head, ["torchrl_pc"], dirty=True), "f.json", "t")
    assert "**Measured on uncommitted changes** of `torchrl_pc`" in dirty
    with pytest.raises(SystemExit, match="no table 'u'"):
        results_pages.render(_fake(head, ["torchrl_pc"]), "f.json", "u")


@pytest.mark.skipif(not GIT, reason="not a git checkout: staleness is not decided")
def test_the_stale_listing_names_each_stale_file_and_its_command(tmp_path, monkeypatch, capsys):
    first = subprocess.run(["git", "rev-list", "--max-parents=0", "HEAD"], cwd=ROOT,
                           capture_output=True, text=True).stdout.split()[0]  # fmt: skip
    head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True,
                          text=True).stdout.strip()  # fmt: skip
    files = {"a_old.json": _fake(first, ["torchrl_pc"]),
             "b_fresh.json": _fake(head, ["torchrl_pc"]),
             "c_dirty.json": _fake(head, ["torchrl_pc"], dirty=True)}  # fmt: skip
    for name, results in files.items():
        (tmp_path / name).write_text(json.dumps(results))
    found = results_pages.stale_files(tmp_path)
    assert [p.name for p, _ in found] == ["a_old.json", "c_dirty.json"]
    monkeypatch.setattr(results_pages, "stale_files", lambda: found)
    monkeypatch.setattr(sys, "argv", ["results_pages.py", "--stale"])
    assert results_pages.main() == 0
    out = capsys.readouterr().out
    assert f"a_old.json: measured on {first}" in out and "b_fresh" not in out
    assert "python benchmarks/x.py" in out and out.endswith("2 stale results files\n")


def test_a_block_joins_the_rows_of_several_results_files():
    a, b = _fake("0" * 40, ["x"]), _fake("0" * 40, ["y"])
    b["tables"]["t"]["rows"] = [["2", "z"]]
    b["provenance"]["command"] = "python benchmarks/y.py"
    text = results_pages.render_joined([("a.json", a), ("b.json", b)], "t")
    assert "| 1 | x\\|y |\n| 2 | z |" in text  # a's rows, then b's, under one header
    assert text.count("| a | b |") == 1 and text.count("- n") == 1  # a shared note once
    assert "`python benchmarks/x.py`" in text and "`python benchmarks/y.py`" in text
    b["tables"]["t"]["columns"] = ["a", "c"]
    with pytest.raises(SystemExit, match="b.json: table 't' has columns"):
        results_pages.render_joined([("a.json", a), ("b.json", b)], "t")


def test_a_hand_edit_inside_a_block_is_caught(tmp_path, monkeypatch):
    page = tmp_path / "docs" / "p.md"
    page.parent.mkdir()
    (tmp_path / "r.json").write_text(json.dumps(_fake("0" * 40, ["x"])))
    page.write_text("intro\n<!-- results: r.json t -->\nold\n<!-- /results -->\nend\n")
    monkeypatch.setattr(results_pages, "ROOT", tmp_path)
    assert results_pages.pages() == [page]
    assert results_pages.update(page) and not results_pages.update(page)  # written, then in sync
    text = page.read_text()
    assert text.startswith("intro\n<!-- results: r.json t -->\n| a | b |") and text.endswith(
        "<!-- /results -->\nend\n"
    )
    page.write_text(text.replace("| 1 |", "| 2 |"))
    ((file, table, body),) = results_pages.blocks(page)
    assert body != results_pages.render(json.loads((tmp_path / file).read_text()), file, table)


def test_a_notebook_is_stale_when_its_code_changed_not_its_outputs(tmp_path, monkeypatch):
    def git(*args):
        subprocess.run(["git", *args], cwd=tmp_path, check=True, capture_output=True)

    def notebook(code: str, output: str) -> str:
        cell = {"cell_type": "code", "source": [code], "outputs": [{"text": output}]}
        return json.dumps({"cells": [{"cell_type": "markdown", "source": ["# n"]}, cell]})

    def commit(code: str, output: str) -> str:
        (tmp_path / "n.ipynb").write_text(notebook(code, output))
        git("add", "n.ipynb")
        git("-c", "user.name=t", "-c", "user.email=t@t", "commit", "-qm", "c")
        return subprocess.run(["git", "rev-parse", "HEAD"], cwd=tmp_path, capture_output=True,
                              text=True).stdout.strip()  # fmt: skip

    git("init", "-q")
    monkeypatch.setattr(results_pages, "ROOT", tmp_path)
    measured = commit("x = 1", "")
    commit("x = 1", "executed: 1")  # the run's outputs saved in place
    assert results_pages.changed_since(measured, ["n.ipynb"]) is False
    commit("x = 2", "executed: 1")
    assert results_pages.changed_since(measured, ["n.ipynb"]) is True
    assert results_pages.changed_since("0" * 40, ["n.ipynb"]) is None  # not in this history


def test_a_change_of_comments_docstrings_or_layout_alone_stales_nothing(tmp_path, monkeypatch):
    """A Python file is read as its syntax tree without docstrings, a YAML file as what it
    loads to: a number measured on the code stays fresh through a docstring moved, a
    comment added or a line re-wrapped, and goes stale when the code or a value does."""

    def git(*args):
        return subprocess.run(["git", *args], cwd=tmp_path, check=True, capture_output=True,
                              text=True).stdout.strip()  # fmt: skip

    def commit(**files: str) -> str:
        for name, text in files.items():
            (tmp_path / name).parent.mkdir(parents=True, exist_ok=True)
            (tmp_path / name).write_text(text)
        git("add", "-A")
        git("-c", "user.name=t", "-c", "user.email=t@t", "commit", "-qm", "c")
        return git("rev-parse", "HEAD")

    git("init", "-q")
    monkeypatch.setattr(results_pages, "ROOT", tmp_path)
    code = 'def f(x):\n    """Double."""\n    return 2 * x\n'
    measured = commit(**{"pkg/m.py": code, "pkg/c.yaml": "a: 1  # one\n", "pkg/d.txt": "x"})
    rewrapped = (
        '"""A module."""\n\n\ndef f(x):  # doubles\n'
        '    """Twice x,\n    the docstring re-wrapped."""\n    return 2 * (\n        x\n    )\n'
    )
    commit(**{"pkg/m.py": rewrapped})
    commit(**{"pkg/c.yaml": "# the config\na: 1\n"})
    assert results_pages.changed_since(measured, ["pkg"]) is False
    assert results_pages.changed_since(measured, ["pkg/m.py", "other"]) is False
    base = git("rev-parse", "HEAD")
    commit(**{"pkg/m.py": code.replace("2 * x", "3 * x")})  # the code
    assert results_pages.changed_since(measured, ["pkg"]) is True
    assert results_pages.changed_since(measured, ["pkg/c.yaml"]) is False
    commit(**{"pkg/c.yaml": "a: 2\n"})  # a value
    assert results_pages.changed_since(base, ["pkg/c.yaml"]) is True
    commit(**{"pkg/d.txt": "x "})  # any other file: its text
    assert results_pages.changed_since(base, ["pkg/d.txt"]) is True
    commit(**{"pkg/n.py": "x = 1\n"})  # an added file
    assert results_pages.changed_since(base, ["pkg/n.py"]) is True
    commit(**{"pkg/m.py": "def f(x:\n"})  # one that does not parse
    assert results_pages.changed_since(base, ["pkg/m.py"]) is True
    # a string that is not the first statement is code (dataclass field docs, values)
    assert results_pages._python_code('x = 1\n"a"\n') != results_pages._python_code('x = 1\n"b"\n')


def _make_targets() -> dict[str, str]:
    """Each Makefile target's recipe text, by target name, and its prerequisites under
    ``"<name> prerequisites"``."""
    out, name = {}, None
    for line in (ROOT / "Makefile").read_text().splitlines():
        head = line.split(":")[0]
        if line and not line[0].isspace() and ":" in line and " " not in head:
            name = head
            out[name] = ""
            out[f"{name} prerequisites"] = line.split(":", 1)[1].split()
        elif name and line.startswith("\t"):
            out[name] += line + "\n"
    return out


@pytest.mark.parametrize("path", _results_files(), ids=lambda p: p.name)
def test_make_results_reruns_the_study_of_each_results_file(path):
    """`make results` (with the targets it runs first) writes every results file again;
    the quick checks' files, `make results-quick`."""
    targets = _make_targets()
    if path.name.endswith("_quick.json"):
        recipe = targets["results-quick"]
    else:
        first = [t for t in targets["results prerequisites"] if t in targets]  # not $(STAMP)
        recipe = "".join(targets[t] for t in ("results", *first))
    loops = ("model_error", "nonlinear")  # written by a loop over plants: <stem>_$$p.json
    assert f"docs/results/{path.name}" in recipe or any(
        f"docs/results/{stem}_$$p.json" in recipe and path.name.startswith(stem + "_")
        for stem in loops
    ), f"no make target writes {path.name}"


#: Pages whose tables describe (keys, plants, scenarios, where an idea lives) and measure
#: nothing: every other page's tables are generated from results files.
DESCRIPTIVE = {
    "README.md",  # the pieces and the study pages: links
    "docs/config.md",  # generated from the config schema (torchrl-pc keys)
    "docs/evaluation.md",
    "docs/integrating_unstable.md",
    "docs/learning.md",
    "docs/nonlinear.md",
    "docs/plants.md",
    "docs/recipes.md",
}


def _tables_outside_blocks(text: str) -> list[str]:
    """The header line of each markdown table of ``text`` outside the results blocks."""
    lines = results_pages.BLOCK.sub("", text).splitlines()
    return [
        line
        for line, below in zip(lines, lines[1:], strict=False)
        if line.startswith("|") and set(below) <= set("|-: ") and below.startswith("|-")
    ]


def test_every_measured_table_comes_from_a_results_file():
    """No table is copied by hand: outside the descriptive pages, a table on a docs page
    or the README sits in a results block (dated records of earlier code are prose)."""
    assert _tables_outside_blocks("| a | b |\n|---|---|\n| 1 | 2 |\n") == ["| a | b |"]
    pages = [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]
    found = {
        str(p.relative_to(ROOT)): tables
        for p in pages
        if str(p.relative_to(ROOT)) not in DESCRIPTIVE
        and (tables := _tables_outside_blocks(p.read_text()))
    }
    assert found == {}
    assert all((ROOT / page).is_file() for page in DESCRIPTIVE)
