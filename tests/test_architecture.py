"""Structure the package promises: no import circle among its modules, and the
stepping code does not probe its own objects with ``getattr``."""
import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PKG = ROOT / "spectralcells"


def import_graph(pkg: Path) -> dict[str, set[str]]:
    """``module -> modules of the package it imports``, at import time or inside a
    function alike (a lazy import hides a circle from the interpreter, not from the
    reader). The package's ``__init__`` is not a node: every module imports it."""
    mods = {p.stem for p in pkg.glob("*.py")} - {"__init__"}
    graph = {}
    for path in pkg.glob("*.py"):
        if path.stem == "__init__":
            continue
        deps = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom):
                if node.level == 1:
                    names = [node.module] if node.module else [a.name for a in node.names]
                elif node.level == 0 and (node.module or "").startswith(pkg.name + "."):
                    names = [node.module.split(".", 1)[1]]
                elif node.level == 0 and node.module == pkg.name:
                    names = [a.name for a in node.names]
                else:
                    continue
                deps.update(n.split(".")[0] for n in names)
            elif isinstance(node, ast.Import):
                deps.update(a.name.split(".")[1] for a in node.names
                            if a.name.startswith(pkg.name + "."))
        graph[path.stem] = {d for d in deps if d in mods and d != path.stem}
    return graph


def find_cycle(graph) -> list[str] | None:
    """One import circle ``[a, b, ..., a]``, or ``None``."""
    state = {}

    def visit(node, path):
        state[node] = "open"
        for dep in sorted(graph.get(node, ())):
            if state.get(dep) == "open":
                return path[path.index(dep):] + [dep]
            if dep not in state:
                found = visit(dep, path + [dep])
                if found:
                    return found
        state[node] = "done"
        return None

    for start in sorted(graph):
        if start not in state:
            found = visit(start, [start])
            if found:
                return found
    return None


def test_no_import_circle_among_the_modules():
    graph = import_graph(PKG)
    assert {"runner", "plotting", "sweep", "analysis", "datasets", "model"} <= set(graph)
    assert "simulation" in graph["runner"]      # the scan sees function-level imports
    cycle = find_cycle(graph)
    assert cycle is None, "import circle: " + " -> ".join(cycle)


def test_the_scan_finds_a_circle(tmp_path):
    pkg = tmp_path / "spectralcells"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("from .a import x\n")
    (pkg / "a.py").write_text("from . import b\nx = 1\n")
    (pkg / "b.py").write_text("def f():\n    from .c import y\n")
    (pkg / "c.py").write_text("import spectralcells.a\ny = 2\n")
    assert find_cycle(import_graph(pkg)) == ["a", "b", "c", "a"]
    (pkg / "c.py").write_text("y = 2\n")
    assert find_cycle(import_graph(pkg)) is None


def test_the_step_does_not_probe_its_objects():
    """The integrator, the layers and the backends call each other's methods; none
    asks whether the other has an attribute."""
    for name in ("timestepping", "backend", "model", "windows", "simulation", "accuracy"):
        text = (PKG / f"{name}.py").read_text()
        assert "getattr(" not in text and "hasattr(" not in text, name
