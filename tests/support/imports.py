"""The package's import graph read from its source: every import statement counts (function-level and
TYPE_CHECKING ones too; a lazy import hides a dependency, it does not remove it), relative ones resolved."""

from __future__ import annotations

import ast
from pathlib import Path

import ltmem

ROOT = Path(ltmem.__file__).parent


def module_file(module: str) -> Path | None:
    """The source file of an ltmem module, or None when `module` names no module (e.g. a class)."""
    parts = module.split(".")[1:]
    for path in (ROOT.joinpath(*parts).with_suffix(".py"), ROOT.joinpath(*parts, "__init__.py")):
        if parts and path.is_file():
            return path
    return ROOT / "__init__.py" if not parts else None


def imports_of(module: str) -> set[str]:
    """The names `module` imports from ltmem: each module imported from, and each module.name it takes."""
    path = module_file(module)
    assert path is not None, module
    package = module.split(".") if path.name == "__init__.py" else module.split(".")[:-1]
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom):
            base = package[: len(package) - node.level + 1] if node.level else []
            source = ".".join([*base, *([node.module] if node.module else [])])
            if source.startswith("ltmem"):
                found |= {source} | {f"{source}.{a.name}" for a in node.names}
        elif isinstance(node, ast.Import):
            found |= {a.name for a in node.names if a.name.startswith("ltmem")}
    return found - {module}


def module_imports(module: str) -> set[str]:
    """The ltmem modules (not classes or functions) that `module` imports."""
    return {m for m in imports_of(module) if module_file(m) is not None}


def package_modules(package: str) -> list[str]:
    """Every module of one sub-package (e.g. "evals"), its __init__ included."""
    return sorted(
        f"ltmem.{package}" if p.stem == "__init__" else f"ltmem.{package}.{p.stem}"
        for p in (ROOT / package).glob("*.py")
    )


def all_modules() -> list[str]:
    """Every module of the package (tests and build output left out)."""
    out = []
    for path in sorted(ROOT.rglob("*.py")):
        parts = list(path.relative_to(ROOT).with_suffix("").parts)
        if parts[0] in {"tests", "build", ".venv"} or any(p.endswith(".egg-info") for p in parts):
            continue
        out.append(".".join(["ltmem", *(parts[:-1] if parts[-1] == "__init__" else parts)]))
    return out


def cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One import cycle of `graph` (module -> modules it imports), or None."""
    done: set[str] = set()

    def visit(module: str, path: list[str]) -> list[str] | None:
        if module in path:
            return path[path.index(module) :] + [module]
        if module in done:
            return None
        for dep in sorted(graph.get(module, ())):
            found = visit(dep, path + [module])
            if found:
                return found
        done.add(module)
        return None

    for module in sorted(graph):
        found = visit(module, [])
        if found:
            return found
    return None
