"""Real memories for query-side tests: a simulated scene ingested by the real store (`SqliteStore`)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from ltmem.evals.simulate import simulate, write_simulation
from ltmem.ingest import Ingestor, load_all
from ltmem.store.sqlite import SqliteStore
from ltmem.store.vectors import ChromaIndex


def simulated_memory(root: Path, seed: int = 7, scene: str = "lab", **options: Any) -> tuple[Path, dict[str, Any]]:
    """Simulate and ingest one scene into `root/mem`; returns the memory folder and the ground truth."""
    result = simulate(seed, scene=scene, **options)
    paths = [p for p in write_simulation(result, root / "scene") if p.parent.name == "sessions"]
    mem = root / "mem"
    with SqliteStore(mem) as store:
        Ingestor(store, index=ChromaIndex(mem)).ingest(load_all(paths))
    return mem, result.ground_truth
