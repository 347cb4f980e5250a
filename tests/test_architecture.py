"""The package's layout: the rooms depend on each other one way only, without cycles; no
module is too long to read in one sitting; the numerical core does no I/O and raises no
user errors; code and docs speak to readers, not to the project's history.

Read from the source text (ast), so every import counts, at module level or inside a
function, and nothing is imported to check it.
"""
from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PKG = ROOT / "securetrack_cli"

#: Each room's floor: a module may import from its own room and from rooms on lower floors.
FLOORS = {
    "errors": 0, "version": 0,
    "model": 1, "data": 1,
    "scenario": 2, "store": 2,
    "bound": 3, "plots": 3,
    "policy": 4, "simulation": 4,
    "workflows": 5,
    "api": 6,
    "cli": 7,
    "__main__": 8, "__init__": 8,
}
#: The numerical core: numpy/scipy/numba in, arrays out.
CORE = ("model", "bound", "policy", "simulation")
#: Compiled kernels may be longer than a reading module (one loop nest per function).
KERNELS = {"bound/kernels/paper.py", "bound/kernels/general.py", "simulation/kernel.py"}
MAX_LINES = 600


def _modules() -> dict[str, Path]:
    out = {}
    for path in sorted(PKG.rglob("*.py")):
        rel = path.relative_to(PKG).with_suffix("")
        parts = list(rel.parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(["securetrack_cli", *parts])] = path
    return out


MODULES = _modules()


def _imports(name: str, path: Path) -> set[str]:
    """Modules of the package that ``name`` imports (resolved, any nesting level)."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    is_pkg = path.name == "__init__.py"
    here = name.split(".") if is_pkg else name.split(".")[:-1]
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names if a.name.startswith("securetrack_cli"))
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = here[:len(here) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            if not mod.startswith("securetrack_cli"):
                continue
            for alias in node.names:  # `from . import chain` imports a module
                sub = f"{mod}.{alias.name}"
                found.add(sub if sub in MODULES else mod)
    return {m for m in found if m in MODULES and m != name}


GRAPH = {name: _imports(name, path) for name, path in MODULES.items()}


def _room(name: str) -> str:
    parts = name.split(".")
    return parts[1] if len(parts) > 1 else "__init__"


def test_every_module_has_a_floor():
    assert {_room(m) for m in MODULES} <= set(FLOORS)


def test_imports_point_down_only():
    wrong = [f"{a} -> {b}" for a, deps in GRAPH.items() for b in deps
             if _room(a) != _room(b) and FLOORS[_room(b)] >= FLOORS[_room(a)]]
    assert not wrong, "imports that point up or sideways:\n" + "\n".join(sorted(wrong))


def test_no_import_cycles():
    state: dict[str, int] = {}
    cycles = []

    def visit(node: str, stack: list[str]) -> None:
        state[node] = 1
        stack.append(node)
        for dep in sorted(GRAPH[node]):
            if state.get(dep) == 1:
                cycles.append(stack[stack.index(dep):] + [dep])
            elif dep not in state:
                visit(dep, stack)
        stack.pop()
        state[node] = 2

    for name in sorted(GRAPH):
        if name not in state:
            visit(name, [])
    assert not cycles, "\n".join(" -> ".join(c) for c in cycles)


def test_the_cycle_finder_finds_a_cycle(monkeypatch):
    """The check above can fail: a cycle put into the graph is reported."""
    a, b = "securetrack_cli.bound.solve", "securetrack_cli.bound.decouple"
    monkeypatch.setitem(GRAPH, b, GRAPH[b] | {a})
    with pytest.raises(AssertionError, match="decouple"):
        test_no_import_cycles()


@pytest.mark.parametrize("name", sorted(MODULES))
def test_modules_read_in_one_sitting(name):
    rel = MODULES[name].relative_to(PKG).as_posix()
    lines = len(MODULES[name].read_text(encoding="utf-8").splitlines())
    assert rel in KERNELS or lines <= MAX_LINES, f"{rel}: {lines} lines"


def test_the_numerical_core_does_no_io_and_raises_no_user_errors():
    bad = []
    for name, path in MODULES.items():
        if _room(name) not in CORE:
            continue
        text = path.read_text(encoding="utf-8")
        tree = ast.parse(text)
        for node in ast.walk(tree):
            if isinstance(node, (ast.Import, ast.ImportFrom)):
                mods = [a.name for a in node.names] if isinstance(node, ast.Import) \
                    else [node.module or ""]
                for m in mods:
                    top = m.split(".")[0]
                    if top in ("h5py", "yaml", "typer", "rich", "matplotlib", "joblib"):
                        bad.append(f"{name} imports {m}")
            if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) \
                    and node.func.id in ("open", "print"):
                bad.append(f"{name} calls {node.func.id}()")
            if isinstance(node, ast.Name) and node.id == "UserError":
                bad.append(f"{name} uses UserError")
    assert not bad, "\n".join(bad)


#: Words that tell the project's history instead of what a thing is.
HISTORY = re.compile(r"\bissues? #?\d+|\(issue\b|\bpreviously\b|\bthe (?:new|old) (?:keys?|kernel|"
                     r"solver|version|form|layout|config)s?\b|\bbefore (?:they|it) existed\b",
                     re.IGNORECASE)


def _reader_texts():
    for path in sorted(PKG.rglob("*.py")):
        yield path
    for folder in ("docs", "configs"):
        for path in sorted((ROOT / folder).rglob("*")):
            if path.is_file() and path.suffix in (".md", ".py", ".yaml", ".json", ".sh"):
                yield path
    yield ROOT / "README.md"


def _history_lines(paths) -> list[str]:
    hits = []
    for path in paths:
        for k, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
            if HISTORY.search(line):
                hits.append(f"{path.relative_to(ROOT)}:{k}: {line.strip()[:100]}")
    return hits


def test_code_and_docs_speak_to_readers_not_history():
    hits = _history_lines(_reader_texts())
    assert not hits, "\n".join(hits)


def test_tests_say_what_they_check_not_history():
    """Test docstrings and comments too (this file aside: it spells the words out)."""
    here = Path(__file__).resolve()
    hits = _history_lines(p for p in sorted((ROOT / "tests").rglob("*.py")) if p != here)
    assert not hits, "\n".join(hits)


def test_commands_write_result_files_one_way():
    """Every command writes its result file through cli.console.save_result (the umask's
    permissions, the line saying a file was replaced), never store.files.save directly."""
    direct = []
    for path in sorted((PKG / "cli").glob("*.py")):
        if path.name == "console.py":
            continue
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and (node.module or "").endswith("store.files") \
                    and any(a.name == "save" for a in node.names):
                direct.append(path.name)
    assert direct == []
