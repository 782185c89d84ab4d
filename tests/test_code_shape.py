"""Small modules and short functions stay that way (the size targets of the core's SB3-shaped layout)."""

import ast
import pathlib

import pytest

PACKAGE = pathlib.Path(__file__).resolve().parents[1] / "sb3_maddpg"
MODULES = sorted(PACKAGE.rglob("*.py"))
MAX_MODULE_LINES = 400
MAX_LINES = {
    # train() as named steps (the target, the critic step, the actor step, ...), each documented, as in td3.py
    PACKAGE / "maddpg" / "maddpg.py": 385,
}
MAX_FUNCTION_LINES = 60
#: The update and the constructors may be longer, as SB3's own are (61-70 lines).
LONG_FUNCTIONS_ALLOWED = {"train", "__init__"}


@pytest.mark.parametrize("module", MODULES, ids=lambda path: str(path.relative_to(PACKAGE)))
def test_modules_are_small(module):
    lines = len(module.read_text().splitlines())
    limit = MAX_LINES.get(module, MAX_MODULE_LINES)
    assert lines <= limit, f"{module.relative_to(PACKAGE)} has {lines} lines (at most {limit}): split it"


@pytest.mark.parametrize("module", MODULES, ids=lambda path: str(path.relative_to(PACKAGE)))
def test_functions_are_short(module):
    long = [
        f"{node.name} ({node.end_lineno - node.lineno + 1} lines, line {node.lineno})"
        for node in ast.walk(ast.parse(module.read_text()))
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef)
        and node.name not in LONG_FUNCTIONS_ALLOWED
        and node.end_lineno - node.lineno + 1 > MAX_FUNCTION_LINES
    ]
    assert not long, f"{module.relative_to(PACKAGE)}: functions over {MAX_FUNCTION_LINES} lines: {long}"
