"""Real memories for query-side tests: a simulated scene ingested by the real store (`SqliteStore`).

`shared_memory` builds each (scene, seed) once per test process, so several test modules reuse one ingest.
"""

from __future__ import annotations

import atexit
import shutil
import tempfile
from pathlib import Path
from typing import Any

from ltmem.commands.shipped import Ingestor
from ltmem.evals.simulate import simulate, write_simulation
from ltmem.ingestion.ingestor import load_all
from ltmem.store.sqlite import SqliteStore
from ltmem.store.vectors import ChromaIndex

_CACHE: dict[tuple[str, int], tuple[Path, dict[str, Any]]] = {}
_ROOT: Path | None = None


def simulated_memory(root: Path, seed: int = 7, scene: str = "lab", **options: Any) -> tuple[Path, dict[str, Any]]:
    """Simulate and ingest one scene into `root/mem`; returns the memory folder and the ground truth."""
    result = simulate(seed, scene=scene, **options)
    paths = [p for p in write_simulation(result, root / "scene") if p.parent.name == "sessions"]
    mem = root / "mem"
    with SqliteStore(mem) as store:
        Ingestor(store, index=ChromaIndex(mem)).ingest(load_all(paths))
    return mem, result.ground_truth


def shared_memory(seed: int = 7, scene: str = "lab") -> tuple[Path, dict[str, Any]]:
    """A read-only-by-convention memory of one simulated scene, built once per process (do not write to it)."""
    global _ROOT
    key = (scene, seed)
    if key not in _CACHE:
        if _ROOT is None:
            _ROOT = Path(tempfile.mkdtemp(prefix="ltmem-query-tests-"))
            atexit.register(shutil.rmtree, _ROOT, True)
        folder = _ROOT / f"{scene}{seed}"
        folder.mkdir()
        _CACHE[key] = simulated_memory(folder, seed=seed, scene=scene)
    return _CACHE[key]
