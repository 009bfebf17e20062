"""The package's size rules, by an AST count of the source: no class over 400 lines, and at
most three functions over 60 lines, each with its reason in a comment right above it
(``# Over 60 lines: ...``)."""

import ast

from conftest import ROOT

PACKAGE = ROOT / "torchrl_pc"
MAX_CLASS, MAX_FUNCTION, LONG_FUNCTIONS = 400, 60, 3


def _nodes():
    for path in sorted(PACKAGE.rglob("*.py")):
        lines = path.read_text().splitlines()
        for node in ast.walk(ast.parse("\n".join(lines), filename=str(path))):
            if isinstance(node, (ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)):
                yield path.relative_to(ROOT), lines, node


def _size(node) -> int:
    return node.end_lineno - node.lineno + 1


def test_no_class_is_over_400_lines():
    big = [f"{p}:{n.name} ({_size(n)})" for p, _, n in _nodes()
           if isinstance(n, ast.ClassDef) and _size(n) > MAX_CLASS]  # fmt: skip
    assert not big, f"classes over {MAX_CLASS} lines: {big}"


def test_at_most_three_long_functions_each_with_its_reason():
    long = [(p, lines, n) for p, lines, n in _nodes()
            if not isinstance(n, ast.ClassDef) and _size(n) > MAX_FUNCTION]  # fmt: skip
    names = [f"{p}:{n.name} ({_size(n)})" for p, _, n in long]
    assert len(long) <= LONG_FUNCTIONS, f"functions over {MAX_FUNCTION} lines: {names}"

    def explained(lines, node) -> bool:
        first = min([node.lineno, *(d.lineno for d in node.decorator_list)])
        return "# Over 60 lines:" in "\n".join(lines[max(0, first - 4) : first])

    unexplained = [f"{p}:{n.name}" for p, lines, n in long if not explained(lines, n)]
    assert not unexplained, f"long functions without their reason above them: {unexplained}"
