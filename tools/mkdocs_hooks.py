"""mkdocs hooks of the docs site (mkdocs.yml ``hooks:``).

The docstrings are numpydoc, written for Sphinx as much as for a terminal: they refer to
other objects with reStructuredText roles (``:class:`~torchrl_pc.plants.LTIPlant```).
mkdocstrings renders the Markdown around them, leaving the role's name in front of the
code span; this hook drops it (and a leading ``~`` keeps only the last dotted name, as
Sphinx shows it), and drops the ``.. math::`` directive line before a formula block.
"""

from __future__ import annotations

import re

_ROLE = re.compile(r":(?:py:)?(?:class|meth|func|attr|data|mod|exc|obj|const):(?=<code>)")
_TILDE = re.compile(r"<code>~(?:[\w]+\.)*([\w]+)</code>")
_MATH = re.compile(r"<p>\.\. math::</p>\s*")


def on_page_content(html: str, **kwargs) -> str:
    """The page's HTML with reST roles and the math directive line removed."""
    return _MATH.sub("", _TILDE.sub(r"<code>\1</code>", _ROLE.sub("", html)))
