"""The layers of docs/architecture.md, read from the source: imports run one way only,
there is no import cycle, and no function grows past what one can read at once."""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
# lower number = lower layer; a module may import only from its own layer or below
LAYERS = {
    "master_slave": 0, "channel": 0,
    "fmus": 1,
    "sysdesc.errors": 2, "sysdesc.files": 2, "sysdesc.description": 2,
    "sysdesc.run": 3,
    "sysdesc.tools": 4,
    "sysdesc": 5, "sysdesc.cli": 5, "sysdesc.commands": 5,
}
MAX_FUNCTION_LINES = 60


def modules():
    for package in ("master_slave", "channel", "fmus", "sysdesc"):
        for path in sorted((ROOT / package).rglob("*.py")):
            rel = path.relative_to(ROOT).with_suffix("")
            parts = list(rel.parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            yield ".".join(parts), path


def layer(module: str) -> int | None:
    best = None
    for prefix, rank in LAYERS.items():
        if module == prefix or module.startswith(prefix + "."):
            if best is None or len(prefix) > len(best[0]):
                best = (prefix, rank)
    return best[1] if best else None


def imports(module: str, path: Path) -> set[str]:
    """Every project module ``module`` imports, at the top or inside a function."""
    tree = ast.parse(path.read_text())
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[:len(base) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module
            for a in node.names:
                # `from . import arm` imports the module arm; `from .arm import X`, the module
                # arm; `from . import X` of a name defined in a package, the package
                sub = f"{target}.{a.name}"
                found.add(sub if sub in KNOWN else target)
    return {m for m in found if m in KNOWN and m != module}


ALL = dict(modules())
KNOWN = set(ALL)


@pytest.mark.parametrize("module", sorted(ALL))
def test_imports_run_downward_only(module):
    here = layer(module)
    for target in imports(module, ALL[module]):
        if module.startswith("sysdesc") and target == "sysdesc":
            # the package's __init__ re-exports everything; modules below it must not use it,
            # except the command line, which sits above it
            assert module in ("sysdesc.cli", "sysdesc.commands"), f"{module} imports the package sysdesc"
            continue
        assert layer(target) <= here, f"{module} (layer {here}) imports {target} (layer {layer(target)})"


def test_physics_and_fmus_never_import_sysdesc():
    for module, path in ALL.items():
        if module.split(".")[0] in ("master_slave", "channel", "fmus"):
            assert not any(t.startswith("sysdesc") for t in imports(module, path)), module


def cycle(graph: dict) -> list | None:
    """An import cycle of ``graph`` (module -> the modules it imports), as a trail, or None."""
    state = {}

    def visit(m, trail):
        if state.get(m) == "done":
            return None
        if state.get(m) == "open":
            return trail + [m]
        state[m] = "open"
        for t in sorted(graph.get(m, ())):
            found = visit(t, trail + [m])
            if found:
                return found
        state[m] = "done"
        return None

    for m in sorted(graph):
        found = visit(m, [])
        if found:
            return found
    return None


def test_no_import_cycle():
    graph = {m: {t for t in imports(m, p) if t != "sysdesc"} for m, p in ALL.items()}
    found = cycle(graph)
    assert found is None, "import cycle: " + " -> ".join(found)


def test_a_cycle_is_found_when_there_is_one(tmp_path):
    """The check can fail: the reader of imports sees a relative import of a sibling, and the
    search finds a cycle three modules long, and none in the same graph without its last edge."""
    p = tmp_path / "mod.py"
    p.write_text("from .engine import run_python\nfrom ..errors import InputError\n")
    assert imports("sysdesc.run.mod", p) >= {"sysdesc.run.engine", "sysdesc.errors"}
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}
    assert cycle(graph) == ["a", "b", "c", "a"]
    assert cycle({**graph, "c": set()}) is None


def long_functions():
    for module, path in ALL.items():
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                body = node.body[1:] if ast.get_docstring(node) else node.body
                length = body[-1].end_lineno - body[0].lineno + 1 if body else 0
                if length > MAX_FUNCTION_LINES:
                    yield f"{module}.{node.name}: {length} lines"


def test_no_function_over_sixty_lines():
    assert list(long_functions()) == []
