"""`ltmem check`: SQLite's own integrity check (on SQLite), then the store's invariants, read in one snapshot.

Each problem is one line; an empty list means the memory is sound. A damaged file raises DamagedStoreError.
"""

from __future__ import annotations

import sqlite3
from dataclasses import dataclass, field

from .base import SqlStore
from .sql import named
from .sqlite import SqliteStore, damaged, is_damage

MAX_REPORTED = 20
"""Problems listed per check: a badly damaged file would give thousands of lines."""

# (what must hold, SQL that returns the rows breaking it, with the environment as the first column)
INVARIANTS: tuple[tuple[str, str], ...] = (
    (
        "observations belong to a session in memory",
        "SELECT environment, session, COUNT(*) FROM observations o WHERE NOT EXISTS (SELECT 1 FROM sessions s"
        " WHERE s.environment = o.environment AND s.idx = o.session) GROUP BY environment, session",
    ),
    (
        "each session holds as many observations as it records",
        "SELECT s.environment, s.idx, s.n_observations, (SELECT COUNT(*) FROM observations o WHERE"
        " o.environment = s.environment AND o.session = s.idx) AS n FROM sessions s WHERE (SELECT COUNT(*) FROM"
        " observations o WHERE o.environment = s.environment AND o.session = s.idx) != s.n_observations",
    ),
    (
        "events belong to a session in memory",
        "SELECT environment, session, COUNT(*) FROM events e WHERE NOT EXISTS (SELECT 1 FROM sessions s"
        " WHERE s.environment = e.environment AND s.idx = e.session) GROUP BY environment, session",
    ),
    (
        "label counts belong to a session in memory",
        "SELECT environment, session, COUNT(*) FROM label_counts c WHERE NOT EXISTS (SELECT 1 FROM sessions s"
        " WHERE s.environment = c.environment AND s.idx = c.session) GROUP BY environment, session",
    ),
    (
        "volatility rows belong to a session and a track in memory",
        "SELECT environment, track_id, session FROM volatility v WHERE NOT EXISTS (SELECT 1 FROM sessions s"
        " WHERE s.environment = v.environment AND s.idx = v.session) OR NOT EXISTS (SELECT 1 FROM tracks t"
        " WHERE t.environment = v.environment AND t.track_id = v.track_id)",
    ),
    (
        "events name tracks that exist",
        "SELECT environment, track_id, COUNT(*) FROM events e WHERE track_id IS NOT NULL AND NOT EXISTS"
        " (SELECT 1 FROM tracks t WHERE t.environment = e.environment AND t.track_id = e.track_id)"
        " GROUP BY environment, track_id",
    ),
    (
        "observations name tracks that exist",
        "SELECT environment, track_id, COUNT(*) FROM observations o WHERE track_id IS NOT NULL AND NOT EXISTS"
        " (SELECT 1 FROM tracks t WHERE t.environment = o.environment AND t.track_id = o.track_id)"
        " GROUP BY environment, track_id",
    ),
    (
        "no event is recorded twice",
        "SELECT environment, session, track_id, type, COUNT(*) FROM events GROUP BY environment, session, track_id,"
        " type, observation_id, position_json, decided_session HAVING COUNT(*) > 1",
    ),
    (
        "an environment's last session is its highest session",
        "SELECT name, last_session, top FROM (SELECT name, last_session, (SELECT COALESCE(MAX(idx), 0) FROM sessions s"
        " WHERE s.environment = e.name) AS top FROM environments e) AS t WHERE last_session != top",
    ),
    (
        "sessions belong to a known environment",
        "SELECT environment, COUNT(*) FROM sessions s WHERE NOT EXISTS (SELECT 1 FROM environments e"
        " WHERE e.name = s.environment) GROUP BY environment",
    ),
)


@dataclass
class CheckReport:
    environments: int = 0
    sessions: int = 0
    checks: int = 0
    problems: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    """Not faults: e.g. a vector index behind SQLite, which the next ingest rebuilds."""


def check_store(store: SqlStore) -> CheckReport:
    report = CheckReport()
    conn = store.conn
    try:
        if isinstance(store, SqliteStore):  # PostgreSQL checks its own pages (and opened only a migrated memory)
            rows = [r[0] for r in store.conn.execute(f"PRAGMA integrity_check({MAX_REPORTED})")]
            report.checks += 1
            if rows != ["ok"]:
                report.problems += [f"SQLite integrity check: {r}" for r in rows]
                return report  # the invariants would read damaged pages
            tables = {r[0] for r in store.conn.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
            if "sessions" not in tables:
                return report  # never ingested into: nothing more to hold
        with store.snapshot():
            report.environments = conn.execute("SELECT COUNT(*) FROM environments").fetchone()[0]
            report.sessions = conn.execute("SELECT COUNT(*) FROM sessions").fetchone()[0]
            for rule, sql in INVARIANTS:
                report.checks += 1
                bad = conn.execute(f"{sql} LIMIT {MAX_REPORTED}").fetchall()
                report.problems += [f"{rule}: violated by {tuple(r)}" for r in bad]
            for r in named(conn.execute("SELECT name, last_session, indexed_session FROM environments")):
                if r["indexed_session"] != r["last_session"]:
                    report.notes.append(
                        f"{r['name']}: the vector index holds sessions up to {r['indexed_session']} of"
                        f" {r['last_session']}; the next ingest (or `ltmem reindex`) rebuilds it"
                    )
    except sqlite3.DatabaseError as exc:
        if is_damage(exc) and isinstance(store, SqliteStore):
            raise damaged(store.db_path, exc) from None
        raise
    return report
