"""Code layout rules of the project (issue 11): no Python file of the package, the agents or the
CLIs over 600 lines, no function over 80 lines, the comfort weights written once."""

import ast
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FILES = sorted((ROOT / "torsioride_env").rglob("*.py")) + sorted((ROOT / "agents").glob("*.py")) \
    + [ROOT / "train.py", ROOT / "evaluate.py"]


def test_files_and_functions_are_short():
    long_files = [f"{f.relative_to(ROOT)}: {n}" for f in FILES if (n := len(f.read_text().splitlines())) > 600]
    long_funcs = []
    for f in FILES:
        for node in ast.walk(ast.parse(f.read_text())):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                n = node.end_lineno - node.lineno + 1
                if n > 80:
                    long_funcs.append(f"{f.relative_to(ROOT)}:{node.lineno} {node.name}: {n}")
    assert len(FILES) > 30 and not long_files and not long_funcs, (long_files, long_funcs)


def test_comfort_weights_written_once():
    """The literal 1.96 appears in code (not comments or docstrings) only in iso2631.py."""
    hits = []
    for f in FILES:
        tree = ast.parse(f.read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.Constant) and isinstance(node.value, float) and node.value == 1.96:
                hits.append(f"{f.relative_to(ROOT)}:{node.lineno}")
    assert [h for h in hits if not re.match(r"torsioride_env/iso2631\.py:", h)] == [], hits
    assert hits, "iso2631.COMFORT_WEIGHTS should hold the literal"
