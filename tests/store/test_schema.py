"""Schema versions: named migrations recorded in the database, applied in order, never downgraded."""

from __future__ import annotations

import sqlite3
from pathlib import Path

import pytest

from ltmem.errors import StoreError
from ltmem.store import schema
from ltmem.store.sqlite import DB_NAME, SqliteStore


def test_an_older_memory_is_migrated_forward_on_open(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(schema, "MIGRATIONS", schema.MIGRATIONS[:1])
    monkeypatch.setattr(schema, "SCHEMA_VERSION", 1)
    SqliteStore(tmp_path).close()
    conn = sqlite3.connect(tmp_path / DB_NAME)
    assert conn.execute("SELECT MAX(version) FROM schema_migrations").fetchone()[0] == 1
    conn.close()
    monkeypatch.undo()
    SqliteStore(tmp_path).close()
    conn = sqlite3.connect(tmp_path / DB_NAME)
    rows = conn.execute("SELECT version, name FROM schema_migrations ORDER BY version").fetchall()
    assert rows == [(i + 1, name) for i, (name, _) in enumerate(schema.MIGRATIONS)]
    assert conn.execute("SELECT COUNT(*) FROM indexed_vectors").fetchone()[0] == 0


def test_a_memory_from_a_newer_ltmem_is_refused(tmp_path: Path) -> None:
    SqliteStore(tmp_path).close()
    conn = sqlite3.connect(tmp_path / DB_NAME)
    conn.execute("INSERT INTO schema_migrations VALUES (99, 'future', 'later')")
    conn.commit()
    conn.close()
    with pytest.raises(StoreError, match="schema version 99"):
        SqliteStore(tmp_path)
