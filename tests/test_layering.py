"""The import graph of the project's own modules: no circles, no upward imports.

Layers, bottom up: ``bookshelf_env`` (the world) < ``solvers`` (leaves) < ``learners`` <
``policies`` (composition) < the scripts. Every import statement counts, also the ones inside
functions (a lazy import is still a dependency).
"""

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("bookshelf_env", "solvers", "learners", "policies")
SCRIPTS = ("evaluate", "train")
FORBIDDEN = {  # importer package -> packages it must not import
    "bookshelf_env": {"solvers", "learners", "policies"},
    "solvers": {"learners", "policies"},
}


def _modules() -> dict[str, Path]:
    out = {name: ROOT / f"{name}.py" for name in SCRIPTS}
    for pkg in PACKAGES:
        for path in (ROOT / pkg).rglob("*.py"):
            parts = path.relative_to(ROOT).with_suffix("").parts
            out[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    return out


def _graph() -> dict[str, set[str]]:
    modules = _modules()
    graph: dict[str, set[str]] = {m: set() for m in modules}
    for name, path in modules.items():
        for node in ast.walk(ast.parse(path.read_text())):
            targets = []
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                targets = [node.module] + [f"{node.module}.{a.name}" for a in node.names]
            graph[name] |= {t for t in targets if t in modules and t != name}
    return graph


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index, low, stack, on, out, counter = {}, {}, [], set(), [], [0]

    def visit(v: str) -> None:
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in graph:
        if v not in index:
            visit(v)
    return out


def test_the_walk_sees_the_whole_project():
    graph = _graph()
    assert {"policies.registry", "solvers.pinned_qp.solver", "learners.knn", "evaluate"} <= set(graph)
    assert "policies.registry" in graph["evaluate"]
    assert "solvers.relaxation" in graph["solvers.miqp"]


def test_no_import_circle_among_the_projects_modules():
    assert _cycles(_graph()) == []


def test_a_circle_would_be_found():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": set()}) == [["a", "b", "c"]]


def test_no_upward_import():
    bad = [
        (m, t)
        for m, targets in _graph().items()
        for t in targets
        if t.split(".")[0] in FORBIDDEN.get(m.split(".")[0], set())
    ]
    assert bad == []


# what a solver leaf may import from solvers/: the model and its views, and records
SHARED = {"solvers", "solvers.model", "solvers.relaxation", "solvers.guesses", "solvers.result"}
RECORDS = {("solvers.bonmin", "solvers.mpcc")}  # Bonmin reuses the MPCC's BuiltNLP record, no solver


def test_no_solver_builds_another():
    for module, targets in _graph().items():
        if not module.startswith("solvers.") or module in SHARED:
            continue
        home = "solvers.pinned_qp" if module.startswith("solvers.pinned_qp") else module
        others = {
            t
            for t in targets
            if t.startswith("solvers.")
            and t not in SHARED
            and not t.startswith(home)
            and (module, t) not in RECORDS
        }
        assert not others, f"{module} imports the solvers {sorted(others)}"
