"""`ltmem migrate`: copy a whole memory between backends (SQLite <-> PostgreSQL), row for row.

The target must be empty: the copy never overwrites a memory, whoever made it. It is written in one transaction
(an interrupted copy leaves the target empty) and verified afterwards: the target's export must be byte-identical
to the source's. The vector index is not copied; it is derived data, rebuilt by the next ingest or `ltmem reindex`.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..errors import ConflictError, StoreError
from .base import SqlStore
from .sql import TABLES

BATCH_ROWS = 2000
"""Rows read and written at a time: a large memory is copied in bounded memory."""


@dataclass
class CopyReport:
    rows: dict[str, int]
    export_bytes: int


def _export(store: SqlStore) -> str:
    return store.export().model_dump_json(by_alias=True, indent=1)


def check_empty(target: SqlStore) -> None:
    """Refuse any target that holds data: a memory (or anything in its tables) is never overwritten."""
    for table in TABLES:
        if target.conn.execute(f"SELECT 1 FROM {table} LIMIT 1").fetchone() is not None:
            held = target.environments()
            what = f"environment(s) {', '.join(held)}" if held else f"rows in {table}"
            raise ConflictError(
                f"the target {target.where} is not empty (it holds {what}); `ltmem migrate` copies only into an"
                " empty memory and never overwrites one: name a new folder or an empty database"
            )


def copy_memory(source: SqlStore, target: SqlStore) -> CopyReport:
    """Copy every row of `source` (read in one snapshot) into the empty `target` (in one transaction)."""
    check_empty(target)
    rows: dict[str, int] = {}
    with source.snapshot() as src, target.transaction() as dst:
        check_empty(target)  # again inside the transaction: nobody filled it meanwhile
        for table in TABLES:
            cur = src.execute(f"SELECT * FROM {table}")
            columns = [d[0] for d in cur.description]
            insert = f"INSERT INTO {table} ({', '.join(columns)}) VALUES ({', '.join('?' * len(columns))})"
            rows[table] = 0
            while batch := cur.fetchmany(BATCH_ROWS):
                dst.executemany(insert, [tuple(r) for r in batch])
                rows[table] += len(batch)
        if target.dialect == "postgresql":  # events keep their ids: PostgreSQL's id sequence must continue after them
            dst.execute(
                "SELECT setval(pg_get_serial_sequence('events', 'id'), COALESCE(MAX(id), 0) + 1, false) FROM events"
            )
    want, got = _export(source), _export(target)
    if got != want:
        raise StoreError(
            f"the copy in {target.where} does not export as {source.where} does; the source is unchanged, the target"
            " should be dropped"
        )
    return CopyReport(rows, len(want.encode()))
