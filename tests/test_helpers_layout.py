"""The tests' own layout, read with ``ast``: what tests share comes from ``tests/helpers``,
never from another test module, and ``tests/conftest.py`` holds only fixtures and pytest
hooks."""

from __future__ import annotations

import ast
from pathlib import Path

TESTS = Path(__file__).resolve().parent


def _test_module_imports(source: str) -> list[str]:
    """The modules ``source`` imports that are test modules or conftest (imports inside
    functions included)."""
    found = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            targets = [node.module] + [f"{node.module}.{a.name}" for a in node.names]
        elif isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        else:
            continue
        for t in targets:
            last = t.rpartition(".")[2]
            if t.split(".")[0] == "tests" and (last.startswith("test_") or last == "conftest"):
                found.append(t)
    return found


def _not_fixtures_or_hooks(source: str) -> list[str]:
    """Top-level definitions of ``source`` other than fixtures and ``pytest_*`` hooks."""
    out = []
    for node in ast.parse(source).body:
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            fixture = any("fixture" in ast.unparse(d) for d in node.decorator_list)
            if not (fixture or node.name.startswith("pytest_")):
                out.append(node.name)
        elif isinstance(node, ast.ClassDef):
            out.append(node.name)
        elif isinstance(node, (ast.Assign, ast.AnnAssign)):
            out.append(ast.unparse(node).split("=")[0].strip())
    return out


def test_no_test_imports_a_test_module_or_conftest() -> None:
    offenders = {str(f.relative_to(TESTS)): found for f in sorted(TESTS.rglob("*.py"))
                 if "node_modules" not in f.parts
                 and (found := _test_module_imports(f.read_text()))}
    assert offenders == {}


def test_conftest_holds_only_fixtures_and_hooks() -> None:
    assert _not_fixtures_or_hooks((TESTS / "conftest.py").read_text()) == []


def test_the_checks_see_what_they_forbid() -> None:
    assert _test_module_imports("from tests.conftest import write_pair\n") == ["tests.conftest"]
    assert _test_module_imports("def f():\n    from tests.eval import test_evaluate\n") == [
        "tests.eval.test_evaluate"]
    assert _test_module_imports("import tests.train.test_trainer as t\n") == [
        "tests.train.test_trainer"]
    assert _test_module_imports("from tests.helpers.raw import write_pair\n") == []
    src = "import pytest\nX = 1\n\ndef helper():\n    pass\n\n@pytest.fixture\ndef f():\n    pass\n"
    assert _not_fixtures_or_hooks(src) == ["X", "helper"]
