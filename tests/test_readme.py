"""The README's Python examples run.

Blocks that name a placeholder path such as <run_dir> are skipped.
"""

import re

import pytest

from conftest import ROOT

BLOCKS = re.findall(r"```python\n(.*?)```", (ROOT / "README.md").read_text(), flags=re.S)


def test_readme_has_examples():
    assert len(BLOCKS) >= 3


@pytest.mark.parametrize("i", range(len(BLOCKS)))
def test_readme_example_runs(i):
    code = BLOCKS[i]
    if "<" in code:
        pytest.skip("needs a run directory")
    namespace: dict = {}
    exec(
        compile(
            "\n".join(BLOCKS[j] for j in range(i) if "<" not in BLOCKS[j]) + "\n" + code,
            f"README block {i}",
            "exec",
        ),
        namespace,
    )
