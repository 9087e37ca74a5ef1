"""Top-k retrieval by appearance: the embedded Chroma index against the exact search, with and without labels."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ltmem.memory.reid import ExactRetriever
from ltmem.memory.state import TrackState
from ltmem.models import Status
from ltmem.store.vectors import ChromaIndex


def tracks(n: int, dim: int = 16) -> list[TrackState]:
    rng = np.random.default_rng(3)
    out = []
    for k in range(n):
        v = rng.normal(size=dim) + 3.0  # one narrow cone, as a CLIP-like embedder gives
        label = ("monitor", "chair", "mug")[k % 3]
        out.append(TrackState(f"T{k:04d}", label, 1, 0.5, 0.5, Status.PRESENT, (k, 0, 0), 1, v / np.linalg.norm(v)))
    return out


def test_chroma_and_the_exact_search_return_the_same_top_k_of_a_label_pool(tmp_path: Path) -> None:
    pool = tracks(30)
    index = ChromaIndex(tmp_path / "mem")
    index.upsert("room", [(t.track_id, t.label, t.appearance) for t in pool])  # type: ignore[misc]
    queries = np.vstack([t.appearance for t in pool[:6]])  # type: ignore[misc]
    chroma, exact = index.retriever("room"), ExactRetriever(pool)
    label = {t.track_id: t.label for t in pool}
    for labels in (None, ["monitor"], ["chair", "mug"]):
        got = chroma.query(queries, 4, labels)
        want = exact.query(queries, 4, labels)
        assert [[tid for tid, _ in hits] for hits in got] == [[tid for tid, _ in hits] for hits in want]
        for hits in got:
            assert len(hits) == 4
            assert labels is None or {label[tid] for tid, _ in hits} <= set(labels)
    # Each track finds itself first, among its label's tracks as among all.
    every = chroma.query(queries, 3, ["monitor", "chair", "mug"])
    assert [hits[0][0] for hits in every] == [t.track_id for t in pool[:6]]
    assert chroma.query(queries, 3, ["sofa"]) == [[] for _ in range(6)]
    assert exact.query(queries, 3, ["sofa"]) == [[] for _ in range(6)]
