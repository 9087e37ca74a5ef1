"""Imports stay one-way: the evaluation side may import perception, never the reverse, and evals/ has no cycle.

Every import statement counts (function-level and TYPE_CHECKING ones too): a lazy import hides a cycle, it does
not remove it."""

from __future__ import annotations

from support.imports import imports_of, package_modules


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
