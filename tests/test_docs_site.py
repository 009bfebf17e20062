"""The docs site (mkdocs.yml): every page in its navigation, every module in its API
reference. `make docs` builds it with warnings as errors (CI runs it)."""

import pkgutil
import re

import torchrl_pc
import yaml

from conftest import ROOT


def _nav_pages(node) -> list[str]:
    if isinstance(node, str):
        return [node]
    if isinstance(node, dict):
        return [p for v in node.values() for p in _nav_pages(v)]
    return [p for v in node for p in _nav_pages(v)]


def _mkdocs() -> dict:
    # mkdocs.yml is plain YAML (no !!python tags), so the safe loader reads it
    return yaml.safe_load((ROOT / "mkdocs.yml").read_text())


def test_every_docs_page_is_in_the_site_navigation():
    nav = _nav_pages(_mkdocs()["nav"])
    pages = sorted(p.relative_to(ROOT / "docs").as_posix() for p in (ROOT / "docs").rglob("*.md"))
    assert sorted(nav) == pages
    assert len(nav) == len(set(nav))


def test_the_api_reference_covers_every_module():
    documented = set()
    for page in (ROOT / "docs" / "api").glob("*.md"):
        documented |= set(re.findall(r"^::: ([\w.]+)$", page.read_text(), flags=re.M))
    modules = {
        m.name
        for m in pkgutil.walk_packages(torchrl_pc.__path__, "torchrl_pc.")
        if not m.ispkg and not m.name.startswith("torchrl_pc.recipes.")
    }
    modules |= {"torchrl_pc.recipes"}  # the recipes' package: the commands and their configs
    assert modules - documented == set(), "modules missing from docs/api/"
    assert documented - modules == set(), "docs/api/ names modules that do not exist"
