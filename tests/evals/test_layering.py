"""Imports stay one-way: the evaluation side may import perception, the reasoning core and the query side, never
the reverse, and the package has no import cycle.

Every import statement counts (function-level and TYPE_CHECKING ones too): a lazy import hides a cycle, it does
not remove it."""

from __future__ import annotations

from support.imports import all_modules, cycle, imports_of, module_imports, package_modules


def _imports(package: str) -> dict[str, set[str]]:
    """Module name -> the ltmem names it imports, for every module of `package` (e.g. "evals")."""
    return {m: imports_of(m) for m in package_modules(package)}


def test_no_perception_module_imports_the_evaluation_side() -> None:
    graph = _imports("perception")
    assert "ltmem.perception.pipeline" in graph
    offenders = {m: sorted(i for i in deps if i.startswith("ltmem.evals")) for m, deps in graph.items()}
    assert {m: d for m, d in offenders.items() if d} == {}


def test_evals_modules_import_each_other_without_a_cycle() -> None:
    graph = _imports("evals")
    edges = {m: {d for d in deps if d in graph and d != "ltmem.evals"} for m, deps in graph.items()}
    assert len(edges) > 20 and "ltmem.evals.parking" in edges["ltmem.evals.simulate"]
    done: set[str] = set()

    def visit(module: str, path: list[str]) -> None:
        if module in path:
            raise AssertionError("import cycle: " + " -> ".join(path[path.index(module) :] + [module]))
        if module in done:
            return
        for dep in sorted(edges[module]):
            visit(dep, path + [module])
        done.add(module)

    for module in sorted(edges):
        visit(module, [])


def test_neither_the_reasoning_core_nor_the_query_side_imports_the_evaluation_side() -> None:
    for package in ("memory", "tools", "server", "store", "ingestion", "llm"):
        graph = _imports(package)
        assert graph, package
        offenders = {m: sorted(i for i in deps if i.startswith("ltmem.evals")) for m, deps in graph.items()}
        assert {m: d for m, d in offenders.items() if d} == {}, package


def test_the_package_has_no_import_cycle() -> None:
    graph = {m: module_imports(m) for m in all_modules()}
    assert len(graph) > 100 and "ltmem.store.opening" in graph["ltmem.commands.ingest"]  # the walk sees lazy imports
    assert cycle(graph) is None, " -> ".join(cycle(graph) or [])
