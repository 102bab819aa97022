"""Every test function checks something: an assert, pytest.raises / warns / fail, numpy.testing or a
helper of the suite's own that asserts (a merge once dropped the three checking lines of a test, which
then ran its 30 cases and asserted nothing)."""

import ast
from pathlib import Path

import pytest

TESTS = Path(__file__).resolve().parent
CHECKING_CALLS = ("raises", "warns", "fail", "approx", "assert_", "testing")  # pytest.raises, np.testing.assert_allclose, ...


def _helpers_that_check(trees) -> set[str]:
    """Names of the suite's functions (any test module or helper) whose bodies check; repeated until no new one."""
    functions = {node.name: node for tree in trees for node in ast.walk(tree) if isinstance(node, ast.FunctionDef)}
    known: set[str] = set()
    while True:
        new = {name for name, node in functions.items() if name not in known and _checks(node, known)}
        if not new:
            return known
        known |= new


def _checks(node: ast.AST, helpers: set[str]) -> bool:
    for sub in ast.walk(node):
        if isinstance(sub, ast.Assert):
            return True
        if isinstance(sub, ast.Call):
            func = sub.func
            name = func.attr if isinstance(func, ast.Attribute) else func.id if isinstance(func, ast.Name) else ""
            dotted = ast.unparse(func)
            if name in helpers or any(word in dotted for word in CHECKING_CALLS):
                return True
    return False


def _modules():
    return {path: ast.parse(path.read_text()) for path in sorted(TESTS.glob("*.py"))}


def test_every_test_function_checks_something():
    modules = _modules()
    helpers = _helpers_that_check(modules.values())
    silent = [f"{path.name}::{node.name}" for path, tree in modules.items() if path.name.startswith("test_")
              for node in tree.body if isinstance(node, ast.FunctionDef) and node.name.startswith("test_") and not _checks(node, helpers)]
    assert not silent, f"test functions that check nothing: {silent}"


def test_the_check_finds_a_silent_test():
    tree = ast.parse("def helper():\n    assert 1\n\ndef test_a():\n    helper()\n\ndef test_b():\n    x = 1\n")
    helpers = _helpers_that_check([tree])
    verdicts = {n.name: _checks(n, helpers) for n in tree.body if n.name.startswith("test_")}
    assert verdicts == {"test_a": True, "test_b": False}
    with pytest.raises(SyntaxError):
        ast.parse("def test_(:")
