"""Helpers for the reliability tests: child-process environments and exports."""

from __future__ import annotations

import os
import sys
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[2]
PYTHON = sys.executable


def child_env() -> dict[str, str]:
    """Environment for `python -m ltmem` children: unbuffered output, no telemetry, no LLM endpoint."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("LTMEM_")}
    env.update(PYTHONUNBUFFERED="1", ANONYMIZED_TELEMETRY="False", HF_HUB_OFFLINE="1", TRANSFORMERS_OFFLINE="1")
    return env


def export_text(mem: Path | str) -> str | None:
    """The memory's export (None when there is no memory yet); `mem` is a folder or a PostgreSQL URL."""
    from ltmem.errors import NotFoundError
    from ltmem.store.opening import open_store
    from ltmem.store.sqlite import DB_NAME

    if isinstance(mem, Path) and not (mem / DB_NAME).exists():
        return None
    try:
        with open_store(mem, read_only=True) as store:
            return store.export().model_dump_json(by_alias=True, indent=1)
    except NotFoundError:  # a database the ingest has not reached yet
        return None


def clear_chroma_cache() -> None:
    """Forget chromadb's per-process clients, so the next ChromaIndex reads what another process wrote."""
    from chromadb.api.shared_system_client import SharedSystemClient

    SharedSystemClient.clear_system_cache()


def reference_exports(session_files: list[Path], mem: Path, chroma_url: str | None = None) -> list[str]:
    """Ingest the sessions one at a time, uninterrupted; element k is the export after the first k sessions."""
    from ltmem.commands.shipped import Ingestor
    from ltmem.ingestion.ingestor import load_all
    from ltmem.models import Export
    from ltmem.store.sqlite import SqliteStore
    from ltmem.store.vectors import ChromaIndex

    empty = Export(sessions=[], tracks=[], events=[]).model_dump_json(by_alias=True, indent=1)
    out = [empty]
    with SqliteStore(mem) as store:
        ingestor = Ingestor(store, index=ChromaIndex(mem, url=chroma_url))
        for path in session_files:
            ingestor.ingest(load_all([path]))
            out.append(store.export().model_dump_json(by_alias=True, indent=1))
    return out


def check_consistent(mem: Path | str) -> int:
    """Check the store's invariants with plain SQL; returns how many sessions it holds. `mem` is a folder or a
    PostgreSQL URL (one environment per memory).

    Every session is whole (its observations, label counts and events all there, nothing of a session that
    is not), the sessions are 1..k, there are no duplicate events, and SQLite's integrity check passes."""
    if isinstance(mem, str):
        import psycopg

        with psycopg.connect(mem, autocommit=True) as pg:
            if pg.execute("SELECT to_regclass('sessions')").fetchone()[0] is None:
                return 0
            pg.execute("BEGIN ISOLATION LEVEL REPEATABLE READ READ ONLY")
            return _consistent_sessions(pg)
    import sqlite3

    from ltmem.store.sqlite import DB_NAME

    if not (mem / DB_NAME).exists():
        return 0
    conn = sqlite3.connect(f"file:{mem / DB_NAME}?mode=ro", uri=True, timeout=30)
    try:
        assert conn.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
        tables = {r[0] for r in conn.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
        if "sessions" not in tables:
            return 0
        conn.execute("BEGIN")
        return _consistent_sessions(conn)
    finally:
        conn.close()


def _consistent_sessions(conn: Any) -> int:
    """The invariants, inside the caller's read transaction (ended here)."""
    sessions = {idx: n for idx, n in conn.execute("SELECT idx, n_observations FROM sessions")}
    k = len(sessions)
    assert set(sessions) == set(range(1, k + 1)), f"sessions are not a prefix: {sorted(sessions)}"
    obs = dict(conn.execute("SELECT session, COUNT(*) FROM observations GROUP BY session").fetchall())
    assert obs == {i: n for i, n in sessions.items() if n}, (obs, sessions)
    for table in ("events", "label_counts", "volatility"):
        extra = {r[0] for r in conn.execute(f"SELECT DISTINCT session FROM {table}")} - set(sessions)
        assert not extra, f"{table} holds rows of sessions not in memory: {extra}"
    with_events = {r[0] for r in conn.execute("SELECT DISTINCT session FROM events")}
    assert with_events == set(sessions), "a session without events, or events without their session"
    dup = conn.execute(
        "SELECT COUNT(*) - (SELECT COUNT(*) FROM (SELECT DISTINCT session, track_id, type, observation_id,"
        " position_json, decided_session FROM events) AS d) FROM events"
    ).fetchone()[0]
    assert dup == 0, f"{dup} duplicate events"
    last = conn.execute("SELECT COALESCE(MAX(last_session), 0) FROM environments").fetchone()[0]
    assert last == k
    conn.execute("COMMIT")
    return int(k)
