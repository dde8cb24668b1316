"""The evaluation service package stays small and acyclic: every module under 400 lines, no import
cycle among the server's modules at import time, and function-level imports (deferred on purpose)
close no cycle but the one listed in ``DEFERRED_CYCLE``."""

from __future__ import annotations

import ast
from pathlib import Path

from test_import_graph import cycles, import_graph

REPO_ROOT = Path(__file__).resolve().parent.parent
SERVER = REPO_ROOT / "server"


def _module_name(path: Path) -> str:
    parts = path.relative_to(REPO_ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _top_level_imports(path: Path) -> set[str]:
    name = _module_name(path)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found = set()
    for node in ast.parse(path.read_text()).body:  # module level only
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = package
            for _ in range(node.level - 1):
                base = base.rpartition(".")[0]
            target = f"{base}.{node.module}" if node.level and node.module else (node.module or base)
            found.add(target)
            found.update(f"{target}.{alias.name}" for alias in node.names)
    return {f for f in found if f.startswith("server")}


def test_every_evaluation_module_is_under_400_lines():
    sizes = {p.name: len(p.read_text().splitlines()) for p in (SERVER / "services" / "evaluation").glob("*.py")}
    assert len(sizes) >= 8 and max(sizes.values()) < 400, sizes


def test_no_import_cycle_among_server_modules():
    modules = {_module_name(p): p for p in SERVER.rglob("*.py")}
    graph = {name: {m for m in _top_level_imports(path) if m in modules and m != name}
             for name, path in modules.items()}
    # A package's __init__ importing its own submodules is not a cycle with them.
    for name in graph:
        graph[name] = {m for m in graph[name] if not m.startswith(name + ".") and not name.startswith(m + ".")}
    assert "server.services.evaluation" in graph["server.services.outbox"]  # the graph sees imports
    assert cycles(graph) == []


# Evaluation, GT loading, leaderboards and the outbox call each other inside functions (planning a
# rescore on load-gt, bumping a board on a result, publishing a rescore): the one cycle allowed.
DEFERRED_CYCLE = {"server.services.catalog", "server.services.leaderboard", "server.services.outbox",
                  "server.services.evaluation", *(f"server.services.evaluation.{m}" for m in (
                      "claims", "compute", "liveness", "lookups", "queueing", "rescore"))}


def test_function_level_imports_close_no_other_cycle_in_server():
    graph = import_graph("server")  # every import, also inside functions
    assert "server.services.upload_validation" in graph["server.services.validation_pool"]  # the graph sees them
    found = [c for c in cycles(graph) if not set(c) <= DEFERRED_CYCLE]
    assert not found, "import cycles in server/: " + "; ".join(" <-> ".join(c) for c in found)
