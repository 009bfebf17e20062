"""The Python examples of the README and of every docs page run.

Each page's blocks run in order in one namespace, as a reader pastes them; blocks that
name a placeholder such as ``<run_dir>`` are skipped (they need a trained run).
"""

import re
import tempfile

import pytest

from conftest import ROOT

PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]


def blocks(page) -> list[str]:
    return re.findall(r"```python\n(.*?)```", page.read_text(), flags=re.S)


def test_the_readme_and_the_docs_have_examples():
    assert len(blocks(ROOT / "README.md")) >= 3
    assert sum(len(blocks(p)) for p in PAGES) >= 10


def test_every_docs_page_is_linked_from_the_readme_or_another_page():
    text = "\n".join(p.read_text() for p in PAGES)
    for page in PAGES[1:]:
        assert page.name in text.replace(page.read_text(), ""), f"{page} is linked from nowhere"


@pytest.mark.parametrize(
    "page",
    [p for p in PAGES if any("<" not in b for b in blocks(p))],
    ids=lambda p: str(p.relative_to(ROOT)),
)
@pytest.mark.slow
def test_page_examples_run(page, tmp_path, monkeypatch):
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))  # an example's mkdtemp lands here
    namespace: dict = {}
    for i, code in enumerate(blocks(page)):
        if "<" in code:
            continue
        try:
            exec(compile(code, f"{page.name} block {i}", "exec"), namespace)
        except Exception as e:  # name the page and the block, keep the traceback
            raise AssertionError(f"{page.relative_to(ROOT)}, python block {i} failed") from e


def test_every_relative_link_resolves():
    for page in PAGES:
        for target in re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", page.read_text()):
            if "://" in target:
                continue
            assert (page.parent / target).exists(), f"{page.relative_to(ROOT)}: {target}"
