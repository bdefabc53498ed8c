"""The shape of the code: layers import only downwards, nothing imports in a cycle, no file
grows past 400 lines. Read from the source, so any new import is checked."""

from __future__ import annotations

import ast
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.unit

ROOT = Path(__file__).parents[1]
PACKAGES = ("harness", "tasks", "policies", "dicart", "baselines")
THIRD_PARTY_OF_CONTRACT = {"numpy", "scipy"}


def _module_name(path: Path) -> str:
    rel = path.relative_to(ROOT).with_suffix("")
    parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
    return ".".join(parts)


def _sources() -> dict[str, Path]:
    return {_module_name(p): p for pkg in PACKAGES for p in sorted((ROOT / pkg).rglob("*.py"))}


def _imports(name: str, path: Path) -> set[str]:
    """Every module ``name`` imports, at module level or inside functions."""
    tree = ast.parse(path.read_text())
    out: set[str] = set()
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")
                anchor = anchor[: len(anchor) - node.level + 1]
                base = ".".join([*anchor, base] if base else anchor)
            out.add(base)
            out.update(f"{base}.{a.name}" for a in node.names)
    return out


def _project_edges() -> dict[str, set[str]]:
    sources = _sources()
    return {name: {m for m in _imports(name, p) if m in sources and m != name} for name, p in sources.items()}


def test_the_contract_imports_only_itself_numpy_scipy_and_the_standard_library() -> None:
    for name, path in _sources().items():
        if not name.startswith("harness.contract"):
            continue
        for mod in _imports(name, path):
            top = mod.split(".")[0]
            if top == "harness":
                assert mod.startswith("harness.contract"), f"{name} imports {mod}"
            else:
                assert top in THIRD_PARTY_OF_CONTRACT or top in sys.stdlib_module_names or top == "__future__", (
                    f"{name} imports {mod}"
                )


def test_the_harness_reaches_tasks_policies_and_dicart_only_through_registries() -> None:
    for name, targets in _project_edges().items():
        if name.startswith("harness"):
            up = sorted(t for t in targets if t.split(".")[0] in ("tasks", "policies", "dicart", "baselines"))
            assert not up, f"{name} imports {up}"


def test_tasks_and_policies_import_only_the_contract_from_the_harness() -> None:
    for name, targets in _project_edges().items():
        if name.split(".")[0] in ("tasks", "policies"):
            bad = sorted(t for t in targets if t.startswith("harness") and not t.startswith("harness.contract"))
            assert not bad, f"{name} imports {bad}"
            assert not any(t.startswith("dicart") for t in targets), f"{name} imports dicart"


def test_the_baselines_are_plugins_of_the_public_api() -> None:
    """A baseline reaches apeloop as a third party's package would: the contract only (its
    estimator API, categories and registries). A-NCSH shares nothing with DICArt either; the
    continuous twin shares DICArt's encoder, heads and data path by design, and nothing else."""
    allowed = {
        "baselines.ancsh": ("harness.contract", "baselines.ancsh", "baselines.common"),
        "baselines.genpose": ("harness.contract", "baselines.genpose", "baselines.common", "dicart"),
        "baselines.common": ("harness.contract",),
    }
    for name, targets in _project_edges().items():
        package = ".".join(name.split(".")[:2])
        if package in allowed:
            bad = sorted(t for t in targets if not t.startswith(allowed[package]))
            assert not bad, f"{name} imports {bad}"
        elif name.startswith("baselines."):
            raise AssertionError(f"{name}: a baseline package the layer rules do not know")
        elif name.split(".")[0] in ("harness", "tasks", "policies", "dicart"):
            assert not any(t.startswith("baselines") for t in targets), f"{name} imports a baseline"


def test_no_module_imports_itself_through_a_cycle() -> None:
    """Explicit imports only; a package's ``__init__`` re-exporting its own modules is no cycle."""
    edges = {n: {t for t in ts if not t.startswith(n + ".")} for n, ts in _project_edges().items()}
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(node: str) -> None:
        state[node] = 1
        stack.append(node)
        for nxt in sorted(edges[node]):
            if state.get(nxt) == 1:
                raise AssertionError("import cycle: " + " -> ".join([*stack[stack.index(nxt) :], nxt]))
            if nxt not in state:
                visit(nxt)
        stack.pop()
        state[node] = 2

    for node in sorted(edges):
        if node not in state:
            visit(node)


def test_no_file_is_over_400_lines() -> None:
    long = {str(p.relative_to(ROOT)): n for p in _sources().values() if (n := len(p.read_text().splitlines())) > 400}
    assert not long, long


def test_analysis_reads_results_and_runs_nothing() -> None:
    """The analysis layer (report, compare, gate, the tolerance curves' reading) reads what runs
    wrote: from the orchestration layer only the configuration, the record types and the run
    directory's reader; running evaluations (the sweep's points) is orchestration's."""
    readers = ("harness.eval.config", "harness.eval.records", "harness.eval.rundir", "harness.eval.jsonfiles")
    for name, targets in _project_edges().items():
        if name.startswith("harness.analysis"):
            bad = sorted(t for t in targets if t.startswith("harness.eval") and t not in readers)
            assert not bad, f"{name} imports {bad}"


def test_the_estimator_server_starts_on_the_contract_alone() -> None:
    """The server an isolated estimator runs in (``python -m harness.remote.server``) imports
    from the project only the contract: followed through every import, the parent packages
    Python imports on the way included, it never reaches ``harness.eval`` (a second's start)."""
    edges = _project_edges()
    allowed = ("harness.contract", "harness.remote")
    assert any(n.startswith("harness.remote.") for n in edges), "harness.remote has no modules"
    for name, targets in edges.items():
        if name.startswith("harness.remote"):
            bad = sorted(t for t in targets if not t.startswith(allowed))
            assert not bad, f"{name} imports {bad}"
    reached: set[str] = set()
    todo = ["harness.remote.server"]
    while todo:
        name = todo.pop()
        if name in reached:
            continue
        reached.add(name)
        parents = [".".join(name.split(".")[:i]) for i in range(1, name.count(".") + 1)]
        todo.extend([*edges[name], *(p for p in parents if p in edges)])
    bad = sorted(n for n in reached if n != "harness" and not n.startswith(allowed))
    assert not bad, f"python -m harness.remote.server imports {bad}"


def test_dicart_uses_the_contract_the_metrics_and_the_public_eval_api() -> None:
    """DICArt is an estimator package beside the harness: the contract, the metrics, the
    mean-pose fit it feeds, and ``harness.eval``'s public names (running episodes, reading runs),
    never the orchestration's own modules."""
    allowed = ("harness.contract", "harness.metrics", "harness.estimators.mean_pose")
    for name, targets in _project_edges().items():
        if name.split(".")[0] == "dicart":
            bad = sorted(
                t for t in targets if t.startswith("harness") and t != "harness.eval" and not t.startswith(allowed)
            )
            assert not bad, f"{name} imports {bad}"


def test_no_function_of_the_harness_tasks_or_policies_is_over_80_lines() -> None:
    """Long functions hide what they do; split by concept (the 400-line file cap is the other
    half of the rule)."""
    long = {}
    for name, path in _sources().items():
        if name.split(".")[0] in ("harness", "tasks", "policies"):
            for node in ast.walk(ast.parse(path.read_text())):
                if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                    n = (node.end_lineno or node.lineno) - node.lineno + 1
                    if n > 80:
                        long[f"{path.relative_to(ROOT)}:{node.name}"] = n
    assert not long, long


def test_the_harness_names_no_category_outside_its_docstrings() -> None:
    """Categories are plug-ins: no name, attribute or string of the harness's code (docstrings
    aside) names a built-in category or task, so a plugin category is served like apeloop's own."""
    words = ("drawer", "laptop", "door")
    found = []
    for name, path in _sources().items():
        if not name.startswith("harness"):
            continue
        tree = ast.parse(path.read_text())
        docstrings = {  # a module's, class's, function's or attribute's: a string standing alone
            id(node.value)
            for node in ast.walk(tree)
            if isinstance(node, ast.Expr) and isinstance(node.value, ast.Constant)
        }
        for node in ast.walk(tree):
            text = None
            if isinstance(node, ast.Constant) and isinstance(node.value, str) and id(node) not in docstrings:
                text = node.value
            elif isinstance(node, ast.Name):
                text = node.id
            elif isinstance(node, ast.Attribute):
                text = node.attr
            if text is not None and any(w in text.lower() for w in words):
                found.append(f"{path.relative_to(ROOT)}:{getattr(node, 'lineno', '?')}: {text[:60]!r}")
    assert not found, found
