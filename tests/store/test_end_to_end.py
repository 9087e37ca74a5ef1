"""End to end on a generated 10-session scene with known ground truth."""

from __future__ import annotations

from pathlib import Path

from ltmem.commands.shipped import Ingestor
from ltmem.evals.metrics import event_score, identity_scores
from ltmem.evals.simulate import simulate, write_simulation
from ltmem.ingestion.ingestor import load_all
from ltmem.store.sqlite import SqliteStore
from ltmem.store.vectors import ChromaIndex


def test_a_generated_ten_session_scene_reaches_event_f1_of_at_least_0_9(tmp_path: Path) -> None:
    result = simulate(7)
    paths = [p for p in write_simulation(result, tmp_path / "scene") if p.parent.name == "sessions"]
    assert len(paths) == 10
    mem = tmp_path / "mem"
    with SqliteStore(mem) as store:
        Ingestor(store, index=ChromaIndex(mem)).ingest(load_all(paths))
        export = store.export().model_dump(mode="json")
    score = event_score(export, result.ground_truth)
    assert score.f1 >= 0.9, (score.missed, score.spurious)
    assert identity_scores(export, result.ground_truth)["purity"] >= 0.95
    held = {s["index"] for s in export["sessions"] if s["held"]}
    assert held == set(result.ground_truth["misaligned_sessions"])
