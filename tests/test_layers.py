"""The package's import direction, read from the source (every import statement, those
inside functions too): a module imports only from its own layer or the layers below.

    base (validation, atomic, lazy, gym_registry) < plants < run_record < envs
    < agents, baselines < evaluation < training < recipes, cli, deploy
"""

import ast
from pathlib import Path

from conftest import ROOT

PACKAGE = ROOT / "torchrl_pc"

#: Top-level part -> its layer (a part imports parts of its layer or below).
LAYER = {
    "validation": 0,
    "atomic": 0,
    "lazy": 0,
    "gym_registry": 0,  # ids and entry points as strings: it imports none of the package
    "plants": 1,
    "run_record": 2,
    "envs": 3,
    "agents": 4,
    "baselines": 4,
    "evaluation": 5,
    "training": 6,
    "recipes": 7,
    "cli": 7,
    "deploy": 7,
}

#: The one import up the layers, and why.
ALLOWED = {
    ("training/recipe.py", "recipes"): "the config directory (CONFIG_DIR) compose_recipe reads",
}


def _part(module: str) -> str | None:
    """``torchrl_pc.<part>...`` -> ``part`` (None for the package itself or others)."""
    names = module.split(".")
    return names[1] if names[0] == "torchrl_pc" and len(names) > 1 else None


def _imports(path: Path):
    """The torchrl_pc parts ``path`` imports, each with its line."""
    tree = ast.parse(path.read_text(), filename=str(path))
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            mods = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            mods = [node.module]
            if node.module == "torchrl_pc":  # from torchrl_pc import envs (not __version__)
                mods = [f"torchrl_pc.{a.name}" for a in node.names if a.name in LAYER]
        else:
            continue
        for m in mods:
            if _part(m) is not None:
                yield _part(m), node.lineno


def test_every_module_imports_only_its_layer_or_below():
    modules = {p.stem for p in PACKAGE.glob("*.py") if p.stem != "__init__"}
    parts = modules | {p.parent.name for p in PACKAGE.glob("*/__init__.py")}
    assert parts <= set(LAYER), f"parts without a layer: {parts - set(LAYER)}"
    upward = []
    for path in sorted(PACKAGE.rglob("*.py")):
        rel = path.relative_to(PACKAGE)
        if rel.name == "__init__.py" and len(rel.parts) == 1:
            continue  # the package's lazy names point everywhere, by design
        own = LAYER[rel.parts[0].removesuffix(".py")]
        for part, line in _imports(path):
            if LAYER[part] > own and (str(rel), part) not in ALLOWED:
                upward.append(f"torchrl_pc/{rel}:{line} imports torchrl_pc.{part}")
    assert not upward, "imports up the layers:\n" + "\n".join(upward)


def test_the_run_record_and_evaluation_import_nothing_from_training():
    for path in [PACKAGE / "run_record.py", *sorted((PACKAGE / "evaluation").rglob("*.py"))]:
        assert "training" not in {p for p, _ in _imports(path)}, path
