"""The package's structure stays one-way: no import circle anywhere in src/winded (every import
statement counts, also those inside functions, since a lazy import is still a dependency), and no
module grows past about 600 lines without a reason in its docstring."""
from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "src" / "winded"
MAX_LINES = 600


def module_files(package: Path) -> dict[str, Path]:
    """Dotted module name -> file, for every .py below `package` (its parent is the import root)."""
    mods = {}
    for path in package.rglob("*.py"):
        parts = list(path.relative_to(package.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        mods[".".join(parts)] = path
    return mods


def import_graph(package: Path) -> dict[str, set[str]]:
    """Module -> modules of the same package it imports.  `from pkg import name` points at
    pkg.name when that is a module, else at pkg; importing a submodule is not counted as
    importing its parent package's __init__ (Python runs it, but that is no design dependency)."""
    mods = module_files(package)
    root = package.name
    graph = {m: set() for m in mods}
    for mod, path in mods.items():
        is_pkg = path.name == "__init__.py"
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), filename=str(path))):
            targets = []
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = mod.split(".")
                    base = base[: len(base) - node.level + (1 if is_pkg else 0)]
                    source = ".".join(base + ([node.module] if node.module else []))
                else:
                    source = node.module or ""
                targets = [f"{source}.{a.name}" if f"{source}.{a.name}" in mods else source for a in node.names]
            graph[mod].update(t for t in targets if t in mods and t != mod and t.split(".")[0] == root)
    return graph


def import_cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan, iterative)."""
    index, low, on_stack, stack, cycles = {}, {}, set(), [], []
    counter = 0
    for start in graph:
        if start in index:
            continue
        work = [(start, iter(sorted(graph[start])))]
        index[start] = low[start] = counter
        counter += 1
        stack.append(start)
        on_stack.add(start)
        while work:
            v, children = work[-1]
            for w in children:
                if w not in index:
                    index[w] = low[w] = counter
                    counter += 1
                    stack.append(w)
                    on_stack.add(w)
                    work.append((w, iter(sorted(graph[w]))))
                    break
                if w in on_stack:
                    low[v] = min(low[v], index[w])
            else:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[v])
                if low[v] == index[v]:
                    comp = []
                    while True:
                        w = stack.pop()
                        on_stack.discard(w)
                        comp.append(w)
                        if w == v:
                            break
                    if len(comp) > 1:
                        cycles.append(sorted(comp))
    return cycles


def test_no_import_cycle_in_the_package():
    graph = import_graph(PACKAGE)
    assert len(graph) > 50  # the walk really saw the package
    assert any(graph.values())
    cycles = import_cycles(graph)
    assert cycles == [], "import circles: " + "; ".join(" <-> ".join(c) for c in cycles)


def _write(root: Path, rel: str, text: str) -> None:
    p = root / rel
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(text)


def test_the_cycle_finder_sees_circles_through_lazy_and_relative_imports(tmp_path):
    pkg = tmp_path / "winded"
    _write(pkg, "__init__.py", "")
    _write(pkg, "a.py", "def f():\n    from winded.b import g\n")      # lazy import
    _write(pkg, "b.py", "from . import c\n")                             # relative, module
    _write(pkg, "c.py", "import winded.a\n")
    _write(pkg, "stage/__init__.py", "from winded.stage.inner import x\n")
    _write(pkg, "stage/inner.py", "x = 1\n")                             # no circle: parent not counted
    _write(pkg, "top.py", "from winded.stage import inner\n")
    cycles = import_cycles(import_graph(pkg))
    assert cycles == [["winded.a", "winded.b", "winded.c"]]


def test_expression_stage_imports_nothing_above_itself():
    above = {"winded.pipeline", "winded.capture", "winded.crowd", "winded.cli", "winded.live", "winded.preview"}
    graph = import_graph(PACKAGE)
    for mod, deps in graph.items():
        if mod == "winded.expression" or mod.startswith("winded.expression."):
            bad = {d for d in deps if any(d == a or d.startswith(a + ".") for a in above)}
            assert not bad, f"{mod} imports {sorted(bad)}"


def test_cli_helpers_import_no_command():
    graph = import_graph(PACKAGE)
    helpers = ("winded.cli.common", "winded.cli.options", "winded.cli.spec")
    # winded.cli.quick dispatches (like winded.cli itself): it runs `animate`
    commands = {m for m in graph if m.startswith("winded.cli.") and m not in helpers + ("winded.cli.quick",)}
    for helper in helpers:
        assert not graph[helper] & commands, f"{helper} imports {sorted(graph[helper] & commands)}"


def test_long_modules_say_why():
    offenders = []
    for path in sorted(PACKAGE.rglob("*.py")):
        text = path.read_text(encoding="utf-8")
        n_lines = text.count("\n")
        if n_lines > MAX_LINES and "Size:" not in (ast.get_docstring(ast.parse(text)) or ""):
            offenders.append(f"{path.relative_to(PACKAGE)} ({n_lines} lines)")
    assert not offenders, (f"modules over {MAX_LINES} lines without a reason: {', '.join(offenders)}; split them, "
                           "or state in the docstring, in a paragraph starting 'Size:', why each is one module")
