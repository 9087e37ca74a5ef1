"""A disk cache of sentence vectors by text, one SQLite file per model, shared by every LT-Mem process.

Encoding the router's 70 prototype questions costs about 0.3 s of a 1 s `ltmem ask`; read back from here
they cost a millisecond. The cache is an optimisation only: a folder that cannot be written, a locked or
damaged file, or a row of the wrong size is logged and skipped, never an error.
"""

from __future__ import annotations

import logging
import sqlite3
import threading
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

log = logging.getLogger(__name__)

MAX_ROWS = 20_000
"""Rows kept per model (about 30 MB at 384 dimensions); the oldest go first."""
MAX_TEXT_CHARS = 1_000
"""Longer texts (rare, and seldom asked twice) are not cached."""
_CHUNK = 500


class VectorCache:
    def __init__(self, conn: sqlite3.Connection, path: Path, dim: int) -> None:
        self._conn: sqlite3.Connection | None = conn
        self.path = path
        self.dim = dim
        self._lock = threading.Lock()

    @classmethod
    def open(cls, folder: Path, name: str, dim: int) -> VectorCache | None:
        path = folder / f"{name}.sqlite"
        try:
            folder.mkdir(parents=True, exist_ok=True)
            conn = sqlite3.connect(path, timeout=2.0, isolation_level=None, check_same_thread=False)
            conn.execute("CREATE TABLE IF NOT EXISTS vectors (text TEXT PRIMARY KEY, vector BLOB NOT NULL)")
        except (OSError, sqlite3.Error) as exc:
            log.info("no sentence-vector cache at %s: %s", path, exc)
            return None
        return cls(conn, path, dim)

    def get(self, texts: Sequence[str]) -> dict[str, np.ndarray]:
        """The cached vectors of those of `texts` that are cached."""
        out: dict[str, np.ndarray] = {}
        wanted = [t for t in texts if len(t) <= MAX_TEXT_CHARS]
        with self._lock:
            for start in range(0, len(wanted), _CHUNK):
                chunk = wanted[start : start + _CHUNK]
                marks = ",".join("?" * len(chunk))
                rows = self._run(f"SELECT text, vector FROM vectors WHERE text IN ({marks})", chunk)
                for text, blob in rows:
                    if isinstance(blob, bytes) and len(blob) == 4 * self.dim:
                        out[text] = np.frombuffer(blob, dtype=np.float32)
        return out

    def put(self, vectors: Mapping[str, np.ndarray]) -> None:
        rows = [(t, np.asarray(v, dtype=np.float32).tobytes()) for t, v in vectors.items() if len(t) <= MAX_TEXT_CHARS]
        if not rows:
            return
        with self._lock:
            if self._conn is None:
                return
            try:
                with self._conn:
                    self._conn.execute("BEGIN IMMEDIATE")
                    self._conn.executemany("INSERT OR REPLACE INTO vectors (text, vector) VALUES (?, ?)", rows)
                    self._conn.execute(
                        "DELETE FROM vectors WHERE rowid <= (SELECT MAX(rowid) FROM vectors) - ?", (MAX_ROWS,)
                    )
            except sqlite3.Error as exc:
                self._give_up(exc)

    def _run(self, sql: str, params: Sequence[str]) -> list[tuple[str, bytes]]:
        if self._conn is None:
            return []
        try:
            return list(self._conn.execute(sql, params))
        except sqlite3.Error as exc:
            self._give_up(exc)
            return []

    def _give_up(self, exc: sqlite3.Error) -> None:
        if isinstance(exc, sqlite3.OperationalError) and "locked" in str(exc):
            log.info("sentence-vector cache %s is busy; not cached this time", self.path)
            return
        log.warning("sentence-vector cache %s is unusable (%s); going on without it", self.path, exc)
        conn, self._conn = self._conn, None
        if conn is not None:
            conn.close()
