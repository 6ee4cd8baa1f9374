"""Code layout rules of the project: short files and functions, the comfort weights written once,
and one-way layers (no import circle, function-local imports counted; the environment package
never imports the agents; a function-local import of a project module only where it is needed
for an optional heavy dependency)."""

import ast
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
FILES = sorted((ROOT / "torsioride_env").rglob("*.py")) + sorted((ROOT / "agents").rglob("*.py")) \
    + [ROOT / "train.py", ROOT / "evaluate.py", ROOT / "tune.py"]
PACKAGES = ("torsioride_env", "agents")
#: layers from the bottom up: a module imports only modules of its own layer or below
LAYERS = (
    ("torsioride_env",),  # physics, terrain, ISO weighting, simulation, the paper, the environment
    ("torsioride_env.control",),
    ("torsioride_env.wrappers", "torsioride_env.twin", "torsioride_env.sb3"),
    ("agents.runs",),
    ("agents.evaluation",),
    ("agents.learning",),
    ("agents.benchmark",),
    ("agents.cli",),
)


def module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


MODULES = {module_name(f): f for f in FILES if module_name(f).split(".")[0] in PACKAGES}


def _target(name: str) -> str | None:
    """The project module an imported dotted name refers to (the longest known prefix)."""
    parts = name.split(".")
    for k in range(len(parts), 0, -1):
        cand = ".".join(parts[:k])
        if cand in MODULES:
            return cand
    return None


def _extension(name: str) -> bool:
    """A compiled extension module of the project (e.g. the env's damper kernel, built from C)."""
    folder = ROOT.joinpath(*name.split(".")[:-1])
    leaf = name.split(".")[-1]
    return (folder / f"{leaf}.c").exists()


def imports_of(mod: str) -> list[tuple[str, int, bool]]:
    """(imported project module, line, inside a function) of every import statement of ``mod``."""
    path = MODULES[mod]
    tree = ast.parse(path.read_text())
    is_pkg = path.name == "__init__.py"
    out = []

    def visit(node, local):
        for child in ast.iter_child_nodes(node):
            inner = local or isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda))
            if isinstance(child, ast.Import):
                for a in child.names:
                    t = _target(a.name)
                    if t:
                        out.append((t, child.lineno, local))
            elif isinstance(child, ast.ImportFrom):
                if child.level:
                    base = mod.split(".") if is_pkg else mod.split(".")[:-1]
                    base = base[:len(base) - child.level + 1]
                    src = ".".join(base + ([child.module] if child.module else []))
                else:
                    src = child.module or ""
                for a in child.names:
                    if _extension(f"{src}.{a.name}"):
                        continue
                    t = _target(f"{src}.{a.name}") or _target(src)
                    if t:
                        out.append((t, child.lineno, local))
            visit(child, inner)

    visit(tree, False)
    return [(t, n, loc) for t, n, loc in out if t != mod]


GRAPH = {m: imports_of(m) for m in MODULES}


def layer_of(mod: str) -> int:
    best, level = -1, None
    for i, prefixes in enumerate(LAYERS):
        for p in prefixes:
            if (mod == p or mod.startswith(p + ".")) and len(p) > best:
                best, level = len(p), i
    return level


def find_cycle(graph: dict) -> list | None:
    """One cycle of the directed graph (a list of modules), or None."""
    color, stack = {}, []

    def dfs(u):
        color[u] = 1
        stack.append(u)
        for v in sorted({t for t, _, _ in graph.get(u, ())}):
            if color.get(v) == 1:
                return stack[stack.index(v):] + [v]
            if color.get(v) is None:
                c = dfs(v)
                if c:
                    return c
        stack.pop()
        color[u] = 2
        return None

    for u in sorted(graph):
        if color.get(u) is None:
            c = dfs(u)
            if c:
                return c
    return None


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


def test_the_import_graph_has_no_circle():
    """Function-local imports included: a circle hidden inside a function is still a circle."""
    assert len(GRAPH) > 60
    assert find_cycle(GRAPH) is None, find_cycle(GRAPH)


def test_the_cycle_finder_finds_a_hidden_circle():
    g = {"a": [("b", 1, False)], "b": [("c", 3, True)], "c": [("a", 7, True)], "d": []}
    assert find_cycle(g) == ["a", "b", "c", "a"]
    assert find_cycle({"a": [("b", 1, False)], "b": []}) is None


def test_the_environment_package_never_imports_the_agents():
    hits = [f"{m}:{n} -> {t}" for m, edges in GRAPH.items() if m.startswith("torsioride_env")
            for t, n, _ in edges if t.startswith("agents")]
    assert hits == []


def test_layers_import_downward_only():
    up = [f"{m}:{n} -> {t}" for m, edges in GRAPH.items() for t, n, _ in edges
          if layer_of(t) is not None and layer_of(m) is not None and layer_of(t) > layer_of(m)]
    assert up == []


def test_no_function_local_import_of_a_project_module():
    """Project modules are imported at the top of a module; a function-local import is for the
    optional heavy dependencies (torch, SB3, optuna, osqp), which are not project modules."""
    local = [f"{m}:{n} -> {t}" for m, edges in GRAPH.items() for t, n, loc in edges if loc]
    assert local == []


@pytest.mark.parametrize("shim", ["agents/vec.py", "torsioride_env/calibrate.py", "agents/controllers.py", "agents/sb3.py"])
def test_no_compatibility_shims(shim):
    assert not (ROOT / shim).exists()
