"""What the store's readers and writer share, for both backends: SQLite (the default, `ltmem.store.sqlite`) and
PostgreSQL (`ltmem.store.postgres`).

A backend supplies a connection with `execute(sql, args)` and `executemany(sql, rows)` (SQLite's `?` placeholders;
PostgreSQL's adapter translates them), `transaction(environment)`, `snapshot()` and `close()`. Everything the
ingest and the query side read or write is written once, in SQL that both dialects accept: the readers
(`ltmem.store.readers`), the writer (`ltmem.store.writer`) and the export (`ltmem.store.export`).
"""

from __future__ import annotations

import json
from collections.abc import Iterator, Sequence
from contextlib import AbstractContextManager
from typing import Any, Protocol, Self

import numpy as np

from ..models import Vec3


class Connection(Protocol):
    """What the shared SQL needs of a backend's connection."""

    def execute(self, sql: str, args: Sequence[Any] = ..., /) -> Any: ...
    def executemany(self, sql: str, rows: Any, /) -> Any: ...


class Backend:
    """A memory's connection and what a backend must provide around it."""

    conn: Connection
    dialect: str
    """"sqlite" or "postgresql"."""
    read_only: bool
    where: str
    """The memory as the user named it, for messages (a folder, or a URL without its password)."""

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        raise NotImplementedError

    def transaction(self, environment: str | None = None) -> AbstractContextManager[Connection]:
        """One write transaction (rolled back on any error). With `environment`, no other writer of that
        environment runs until it ends; writers of other environments may (PostgreSQL) or may not (SQLite)."""
        raise NotImplementedError

    def snapshot(self) -> AbstractContextManager[Connection]:
        """A read transaction: every query inside sees the same committed sessions."""
        raise NotImplementedError

    _id_list = "(?)"
    """SQL for "one of the ids in the argument" (dialect-specific; `_id_list_arg` makes the argument)."""

    def _id_list_arg(self, ids: Sequence[str]) -> Any:
        raise NotImplementedError


TABLES = (
    "environments",
    "sessions",
    "tracks",
    "observations",
    "events",
    "volatility",
    "label_counts",
    "indexed_vectors",
    "calibration",
    "label_similarity",
)
"""Every table of a memory (schema_migrations aside), parents first: what `ltmem migrate` copies."""


def named(cursor: Any) -> Iterator[dict[str, Any]]:
    """A cursor's rows by column name (both backends' cursors describe their columns, name first)."""
    names = [d[0] for d in cursor.description]
    for row in cursor:
        yield dict(zip(names, row, strict=True))


def named_one(cursor: Any) -> dict[str, Any] | None:
    """The first row by column name, or None."""
    return next(named(cursor), None)


def to_json(value: Any) -> str:
    return json.dumps(value, separators=(",", ":"), ensure_ascii=False)


def vec_from_json(text: str | None) -> Vec3 | None:
    if text is None:
        return None
    v = json.loads(text)
    return None if v is None else (float(v[0]), float(v[1]), float(v[2]))


def blob(arr: np.ndarray | None) -> bytes | None:
    return None if arr is None else np.asarray(arr, dtype=np.float32).tobytes()


def unblob(data: bytes | None) -> np.ndarray | None:
    return None if data is None else np.frombuffer(data, dtype=np.float32).copy()


def upsert(table: str, columns: Sequence[str], key: Sequence[str]) -> str:
    """INSERT that replaces the row with the same key: the one form SQLite and PostgreSQL both accept."""
    updates = ", ".join(f"{c} = excluded.{c}" for c in columns if c not in key)
    return (
        f"INSERT INTO {table} ({', '.join(columns)}) VALUES ({', '.join('?' * len(columns))})"
        f" ON CONFLICT ({', '.join(key)}) DO UPDATE SET {updates}"
    )
