"""The vector index over track appearance: one Chroma collection per environment.

It is an index, not a source of truth: SQLite holds every appearance vector, and the collection can be
rebuilt from it at any time (`ltmem reindex`, or automatically when it lags behind SQLite after a crash).
"""

from __future__ import annotations

import logging
import os
import re
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import StoreError, VectorIndexError

log = logging.getLogger(__name__)


TIE_SLACK = 5
"""Extra neighbours fetched beyond k so that ties at the cut are broken by track id, not by chance."""


def collection_name(env: str) -> str:
    return "ltmem-" + re.sub(r"[^A-Za-z0-9_-]", "-", env) + "-tracks"


@contextmanager
def _guard(where: str, what: str) -> Iterator[None]:
    """Chroma's own errors (a server gone, a refused request) become one StoreError naming the index."""
    try:
        yield
    except StoreError:
        raise
    except Exception as exc:  # chromadb and httpx raise many kinds; all mean "the index failed"
        raise VectorIndexError(f"vector index at {where}: {what} failed: {type(exc).__name__}: {exc}") from None


class ChromaIndex:
    """Chroma, embedded (a folder beside the SQLite file) or a server (`url`, e.g. http://127.0.0.1:8000).

    Every failure is a StoreError. The index is written after SQLite commits a session, so a failure there
    leaves SQLite ahead of the index, which the next ingest (or `ltmem reindex`) rebuilds."""

    def __init__(self, memory_dir: str | Path | None = None, *, url: str | None = None) -> None:
        os.environ.setdefault("ANONYMIZED_TELEMETRY", "False")
        import chromadb
        from chromadb.config import Settings

        settings = Settings(anonymized_telemetry=False, allow_reset=True)
        try:
            if url:
                from urllib.parse import urlparse

                u = urlparse(url)
                self.client: Any = chromadb.HttpClient(
                    host=u.hostname or "127.0.0.1", port=u.port or 8000, ssl=u.scheme == "https", settings=settings
                )
            else:
                assert memory_dir is not None
                # Absolute: chromadb caches clients per path string, and a relative one means another folder
                # once the process changes its working folder.
                folder = (Path(memory_dir) / "chroma").resolve()
                self.client = chromadb.PersistentClient(path=str(folder), settings=settings)
        except Exception as exc:  # chromadb raises many kinds; all mean "no index here"
            hint = "" if url else "; `ltmem reindex` moves a broken index folder aside and rebuilds it from SQLite"
            raise VectorIndexError(f"cannot open the vector index: {exc}{hint}") from None
        self.where = url or str(Path(memory_dir or ".") / "chroma")
        self._collections: dict[str, Any] = {}

    def _collection(self, env: str) -> Any:
        if env not in self._collections:
            with _guard(self.where, f"opening the collection of {env!r}"):
                self._collections[env] = self.client.get_or_create_collection(
                    name=collection_name(env), embedding_function=None, configuration={"hnsw": {"space": "cosine"}}
                )
        return self._collections[env]

    def upsert(self, env: str, items: Sequence[tuple[str, str, np.ndarray]]) -> None:
        if not items:
            return
        col = self._collection(env)
        what = (
            f"writing {len(items)} track vector(s) of {env!r} (SQLite holds them: the next ingest or"
            " `ltmem reindex` rebuilds the index)"
        )
        with _guard(self.where, what):
            for start in range(0, len(items), 4000):
                chunk = items[start : start + 4000]
                col.upsert(
                    ids=[tid for tid, _, _ in chunk],
                    embeddings=np.vstack([v for _, _, v in chunk]).astype(np.float32),
                    metadatas=[{"label": label} for _, label, _ in chunk],
                )

    def count(self, env: str) -> int:
        col = self._collection(env)
        with _guard(self.where, f"counting the vectors of {env!r}"):
            return int(col.count())

    def drop(self, env: str) -> None:
        self._collections.pop(env, None)
        try:
            self.client.delete_collection(collection_name(env))
        except Exception:  # absent already
            log.debug("collection for %s did not exist", env)

    def rebuild(self, env: str, items: Sequence[tuple[str, str, np.ndarray]]) -> None:
        self.drop(env)
        self.upsert(env, items)

    def retriever(self, env: str) -> ChromaRetriever:
        return ChromaRetriever(self, env)


class ChromaRetriever:
    """The engine's Retriever protocol over one environment's collection."""

    def __init__(self, index: ChromaIndex, env: str) -> None:
        self.index = index
        self.env = env

    def query(self, vectors: np.ndarray, k: int) -> list[list[tuple[str, float]]]:
        col = self.index._collection(self.env)
        with _guard(self.index.where, f"querying the vectors of {self.env!r}"):
            n = col.count()
            if n == 0 or len(vectors) == 0:
                return [[] for _ in range(len(vectors))]
            # Ask for a few more than k: look-alikes tie, and which of them an approximate search returns
            # first varies between processes. Ranking by (similarity, track id) makes the cut reproducible.
            res = col.query(
                query_embeddings=vectors.astype(np.float32), n_results=min(k + TIE_SLACK, n), include=["distances"]
            )
        # cosine space: distance = 1 - cosine similarity
        out = []
        for ids, dists in zip(res["ids"], res["distances"], strict=True):
            hits = sorted(
                ((round(1.0 - float(d), 5), tid) for tid, d in zip(ids, dists, strict=True)),
                key=lambda h: (-h[0], h[1]),
            )
            out.append([(tid, sim) for sim, tid in hits[:k]])
        return out
