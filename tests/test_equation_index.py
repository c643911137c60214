"""solver.EQUATIONS is true: each of the paper's 16 equations is cited as "Lewis eq. N" (or in
a "Lewis eqs. a-b" range) by exactly one docstring in solver/, the indexed function's, and
that function exists."""

from __future__ import annotations

import ast
import importlib
import re
from collections import defaultdict
from pathlib import Path

from solver import EQUATIONS

SOLVER = Path(__file__).resolve().parent.parent / "solver"
CITATION = re.compile(r"Lewis eqs?\. (\d+)(?:-(\d+))?")


def _cited(docstring: str | None) -> set[int]:
    cited: set[int] = set()
    for first, last in CITATION.findall(docstring or ""):
        cited.update(range(int(first), int(last or first) + 1))
    return cited


def _claims() -> dict[int, list[str]]:
    """Equation -> the qualified names of the functions whose docstrings cite it."""
    claims: dict[int, list[str]] = defaultdict(list)

    def visit(node: ast.AST, prefix: str) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
                name = f"{prefix}.{child.name}"
                if not isinstance(child, ast.ClassDef):
                    for equation in _cited(ast.get_docstring(child)):
                        claims[equation].append(name)
                visit(child, name)

    for file in sorted(SOLVER.rglob("*.py")):
        module = ".".join(file.relative_to(SOLVER.parent).with_suffix("").parts)
        visit(ast.parse(file.read_text()), module.removesuffix(".__init__"))
    return claims


def test_every_equation_is_implemented_by_exactly_the_indexed_function():
    claims = _claims()
    assert sorted(EQUATIONS) == list(range(1, 17))
    for equation, name in EQUATIONS.items():
        assert claims.get(equation) == [name], f"eq. {equation}: cited by {claims.get(equation)}"
    assert set(claims) <= set(EQUATIONS), f"cited but not indexed: {set(claims) - set(EQUATIONS)}"


def test_the_indexed_functions_exist():
    for name in set(EQUATIONS.values()):
        parts = name.split(".")
        for split in range(len(parts) - 1, 0, -1):
            try:
                target = importlib.import_module(".".join(parts[:split]))
            except ModuleNotFoundError:
                continue
            for attribute in parts[split:]:
                target = getattr(target, attribute)
            assert callable(target), name
            break
        else:
            raise AssertionError(f"{name} does not resolve")
