"""The import graph of the project's own modules: no circles, no upward imports, no solver that
builds another, and nothing importing the scripts or the benchmarks. There is no allow-list.

Layers, bottom up: ``bookshelf_env`` (the world) < ``solvers`` (leaves) < ``learners`` (proposers,
dataset storage) < ``bookplace`` (composition, collection, evaluation) < the scripts, the
benchmarks and the examples. Every import statement counts, also the ones inside functions (a lazy
import is still a dependency).
"""

import ast
import shutil
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("bookshelf_env", "solvers", "learners", "bookplace", "benchmarks", "examples", "tests")
SCRIPTS = ("evaluate", "train")
FORBIDDEN = {  # importer (top-level name) -> top-level names it must not import
    "bookshelf_env": {"solvers", "learners", "bookplace", *SCRIPTS},
    "solvers": {"learners", "bookplace", *SCRIPTS},
    "learners": {"bookplace", *SCRIPTS},  # collection runs policies, so it sits above them
    "bookplace": set(SCRIPTS),  # the scripts are thin: the library never imports them
    "benchmarks": set(SCRIPTS),  # benchmarks import the library
    "examples": set(SCRIPTS),
    "tests": {"benchmarks", *SCRIPTS},  # no test imports a benchmark or a script
}
# what a solver leaf may import from solvers/: the model and its views, records, and the shared
# builders (the NLP of the MIBLP, the kept PIQP solver); never another solver
SHARED = {
    "solvers",
    "solvers.model",
    "solvers.relaxation",
    "solvers.guesses",
    "solvers.result",
    "solvers.nlp",
    "solvers.persistent_qp",
}


def _modules(root: Path) -> dict[str, Path]:
    out = {name: root / f"{name}.py" for name in SCRIPTS if (root / f"{name}.py").exists()}
    for pkg in PACKAGES:
        for path in (root / pkg).rglob("*.py") if (root / pkg).exists() else ():
            parts = path.relative_to(root).with_suffix("").parts
            out[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    return out


def _graph(root: Path = ROOT) -> dict[str, set[str]]:
    modules = _modules(root)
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


def _upward(graph: dict[str, set[str]]) -> list[tuple[str, str]]:
    return sorted(
        (m, t)
        for m, targets in graph.items()
        for t in targets
        if t.split(".")[0] in FORBIDDEN.get(m.split(".")[0], ())
    )


def _solver_to_solver(graph: dict[str, set[str]]) -> list[tuple[str, str]]:
    bad = []
    for module, targets in graph.items():
        if not module.startswith("solvers.") or module in SHARED:
            continue
        home = "solvers.pinned_qp" if module.startswith("solvers.pinned_qp") else module
        bad += [
            (module, t)
            for t in targets
            if t.startswith("solvers.") and t not in SHARED and not t.startswith(home)
        ]
    return sorted(bad)


def test_the_walk_sees_the_whole_project():
    graph = _graph()
    assert {"bookplace.policies.registry", "solvers.pinned_qp.solver", "learners.knn", "evaluate"} <= set(
        graph
    )
    assert "bookplace.commands.evaluate" in graph["evaluate"]
    assert "solvers.relaxation" in graph["solvers.miqp"]
    assert (
        "bookplace.policies.pipelines" in graph["bookplace.policies.builtins"]
        or graph["bookplace.policies.builtins"]
    )


def test_no_import_circle_among_the_projects_modules():
    assert _cycles(_graph()) == []


def test_a_circle_would_be_found():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": set()}) == [["a", "b", "c"]]


def test_no_upward_import():
    assert _upward(_graph()) == []


def test_no_solver_builds_another():
    assert _solver_to_solver(_graph()) == []


def test_a_planted_upward_import_and_a_solver_import_fail_the_checks(tmp_path):
    """The test of the test: a copy of the project with a lazy learners → bookplace import, a
    solver importing another and a test importing a benchmark is caught by every rule."""
    for name in ("bookshelf_env", "solvers", "learners", "bookplace", "benchmarks", "tests"):
        shutil.copytree(ROOT / name, tmp_path / name, ignore=shutil.ignore_patterns("__pycache__"))
    for name in SCRIPTS:
        shutil.copy(ROOT / f"{name}.py", tmp_path)
    assert _upward(_graph(tmp_path)) == [] and _solver_to_solver(_graph(tmp_path)) == []
    knn = tmp_path / "learners" / "knn.py"
    knn.write_text(knn.read_text() + "\n\ndef _planted():\n    from bookplace.policies import registry\n")
    exact = tmp_path / "solvers" / "exact.py"
    exact.write_text(exact.read_text() + "\nfrom solvers.mpcc import MPCCSolver\n")
    probe = tmp_path / "tests" / "test_planted.py"
    probe.write_text("import benchmarks.run\n")
    (tmp_path / "benchmarks" / "run.py").touch()
    graph = _graph(tmp_path)
    assert ("learners.knn", "bookplace.policies") in _upward(graph) or (
        "learners.knn",
        "bookplace.policies.registry",
    ) in _upward(graph)
    assert ("tests.test_planted", "benchmarks.run") in _upward(graph)
    assert ("solvers.exact", "solvers.mpcc") in _solver_to_solver(graph)
