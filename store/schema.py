"""The schema as named, ordered migrations, each recorded in `schema_migrations`: written for SQLite, translated
for PostgreSQL (`postgres_ddl`), so both backends hold the same tables and versions."""

from __future__ import annotations

import re
import sqlite3
from datetime import UTC, datetime
from typing import Any

from ..errors import StoreError

MIGRATIONS: list[tuple[str, str]] = [
    (
        "tri-memory",
        """
        CREATE TABLE environments (
            name TEXT PRIMARY KEY,
            embedding_dim INTEGER,
            last_session INTEGER NOT NULL DEFAULT 0,
            last_applied_session INTEGER NOT NULL DEFAULT 0,
            next_track_number INTEGER NOT NULL DEFAULT 1,
            indexed_session INTEGER NOT NULL DEFAULT 0
        );
        CREATE TABLE sessions (
            environment TEXT NOT NULL,
            idx INTEGER NOT NULL,
            session_id TEXT NOT NULL,
            recorded_at TEXT,
            metadata_json TEXT NOT NULL,
            digest TEXT NOT NULL,
            document_json TEXT NOT NULL,
            source TEXT,
            held INTEGER NOT NULL,
            anchor_displacement_m REAL,
            anchors INTEGER NOT NULL,
            n_observations INTEGER NOT NULL,
            matches INTEGER NOT NULL,
            new_tracks INTEGER NOT NULL,
            holds INTEGER NOT NULL,
            judge_calls INTEGER NOT NULL,
            tokens_prompt INTEGER NOT NULL,
            tokens_completion INTEGER NOT NULL,
            ingested_at TEXT NOT NULL,
            PRIMARY KEY (environment, idx)
        );
        -- Live memory: one row per track, its current confirmed state and hypotheses.
        CREATE TABLE tracks (
            environment TEXT NOT NULL,
            track_id TEXT NOT NULL,
            label TEXT NOT NULL,
            created_session INTEGER NOT NULL,
            v0 REAL NOT NULL,
            volatility REAL NOT NULL,
            status TEXT NOT NULL,
            position_json TEXT,
            last_seen_session INTEGER,
            appearance BLOB,
            support INTEGER NOT NULL,
            move_count INTEGER NOT NULL,
            change_count INTEGER NOT NULL,
            hypotheses_json TEXT NOT NULL,
            pending_json TEXT NOT NULL,
            PRIMARY KEY (environment, track_id)
        );
        -- The tracks' observation history, with each re-identification decision and its evidence.
        CREATE TABLE observations (
            environment TEXT NOT NULL,
            session INTEGER NOT NULL,
            observation_id TEXT NOT NULL,
            label TEXT NOT NULL,
            x REAL NOT NULL, y REAL NOT NULL, z REAL NOT NULL,
            track_id TEXT,
            decision TEXT NOT NULL,
            score REAL,
            evidence_json TEXT NOT NULL,
            volume REAL,
            confidence REAL,
            embedding BLOB,
            PRIMARY KEY (environment, session, observation_id)
        );
        CREATE INDEX observations_by_track ON observations (environment, track_id, session);
        -- Delta memory: append-only event log.
        CREATE TABLE events (
            id INTEGER PRIMARY KEY AUTOINCREMENT,
            environment TEXT NOT NULL,
            session INTEGER NOT NULL,
            track_id TEXT,
            type TEXT NOT NULL,
            observation_id TEXT,
            position_json TEXT,
            previous_position_json TEXT,
            displacement_m REAL,
            decided_session INTEGER,
            details_json TEXT NOT NULL
        );
        CREATE INDEX events_by_session ON events (environment, session);
        CREATE INDEX events_by_track ON events (environment, track_id, session);
        -- Meta memory: volatility history and per-session counts per label.
        CREATE TABLE volatility (
            environment TEXT NOT NULL,
            track_id TEXT NOT NULL,
            session INTEGER NOT NULL,
            value REAL NOT NULL,
            PRIMARY KEY (environment, track_id, session)
        );
        CREATE TABLE label_counts (
            environment TEXT NOT NULL,
            session INTEGER NOT NULL,
            label TEXT NOT NULL,
            count INTEGER NOT NULL,
            PRIMARY KEY (environment, session, label)
        );
        """,
    ),
    (
        "index-mirror",
        """
        -- The appearance vector each track has in the vector index. Re-indexing a vector is costly in Chroma,
        -- so a track is re-indexed only when its running appearance has drifted from what the index holds.
        CREATE TABLE indexed_vectors (
            environment TEXT NOT NULL,
            track_id TEXT NOT NULL,
            vector BLOB NOT NULL,
            PRIMARY KEY (environment, track_id)
        );
        """,
    ),
    (
        "events-by-id",
        """
        -- Paging through one environment's Delta log in id order without sorting the whole log.
        CREATE INDEX events_by_id ON events (environment, id);
        """,
    ),
    (
        "integrity-and-calibration",
        """
        -- The structural integrity check's outcome per session (status, anchors, residual, estimated error).
        ALTER TABLE sessions ADD COLUMN integrity_json TEXT;
        -- A track's own position noise (squared displacements in sessions judged unchanged): its motion tolerance.
        ALTER TABLE tracks ADD COLUMN residuals_json TEXT NOT NULL DEFAULT '[]';
        -- The appearance calibration's samples per environment, as of its last session.
        CREATE TABLE calibration (
            environment TEXT PRIMARY KEY,
            samples_json TEXT NOT NULL
        );
        -- Text-model similarities of label pairs already computed (a cache: label compatibility needs no model
        -- for labels the memory has seen).
        CREATE TABLE label_similarity (
            a TEXT NOT NULL,
            b TEXT NOT NULL,
            similarity REAL NOT NULL,
            PRIMARY KEY (a, b)
        );
        """,
    ),
    (
        "build-config",
        """
        -- The reasoning-layer configuration the environment's last ingest ran with (JSON of ltmem.config.Config):
        -- the read side answers with it, so an ablation's memory is answered with its own thresholds.
        ALTER TABLE environments ADD COLUMN config_json TEXT;
        """,
    ),
    (
        "appearance-looks",
        """
        -- How many embeddings each track's running appearance blends (the calibration compares cosines against
        -- blends of many sightings and of one on one scale). Earlier memories count the observations that
        -- matched or founded a track with an appearance (embeddings from files are not kept per observation).
        ALTER TABLE tracks ADD COLUMN looks INTEGER NOT NULL DEFAULT 0;
        UPDATE tracks SET looks = (
            SELECT COUNT(*) FROM observations o
            WHERE o.environment = tracks.environment AND o.track_id = tracks.track_id
                AND o.decision IN ('MATCH', 'NEW_TRACK')
        ) WHERE appearance IS NOT NULL;
        """,
    ),
    (
        "track-aliases",
        """
        -- Labels a track was re-identified under that label compatibility does not relate to its own (a detector's
        -- synonym the text model misses): the track answers to them in later sessions.
        ALTER TABLE tracks ADD COLUMN aliases_json TEXT NOT NULL DEFAULT '[]';
        """,
    ),
]

SCHEMA_VERSION = len(MIGRATIONS)


CREATE_MIGRATIONS_TABLE = (
    "CREATE TABLE IF NOT EXISTS schema_migrations"
    " (version INTEGER PRIMARY KEY, name TEXT NOT NULL, applied_at TEXT NOT NULL)"
)
RECORD_MIGRATION = "INSERT INTO schema_migrations (version, name, applied_at) VALUES (?, ?, ?)"


def check_version(current: int) -> None:
    """A memory written by a newer ltmem is refused, never downgraded."""
    if current > SCHEMA_VERSION:
        raise StoreError(
            f"the memory has schema version {current}; this ltmem knows up to {SCHEMA_VERSION}: upgrade ltmem"
        )


def pending(current: int) -> list[tuple[list[str], tuple[int, str, str]]]:
    """The migrations after version `current`: each one's statements and its `schema_migrations` row."""
    check_version(current)
    now = datetime.now(UTC).isoformat(timespec="seconds")
    return [
        ([s for s in sql.split(";") if s.strip()], (version, name, now))
        for version, (name, sql) in enumerate(MIGRATIONS, start=1)
        if version > current
    ]


def migrate(conn: sqlite3.Connection) -> None:
    """Bring the database to SCHEMA_VERSION, each migration in its own transaction."""
    conn.execute(CREATE_MIGRATIONS_TABLE)
    current = conn.execute("SELECT COALESCE(MAX(version), 0) FROM schema_migrations").fetchone()[0]
    for statements, row in pending(current):
        with conn:
            conn.execute("BEGIN IMMEDIATE")
            for statement in statements:
                conn.execute(statement)
            conn.execute(RECORD_MIGRATION, row)


# -- PostgreSQL: the same migrations, their DDL translated --------------------------------------------------

_PG_TYPES = (
    (re.compile(r"\bINTEGER PRIMARY KEY AUTOINCREMENT\b"), "BIGINT GENERATED BY DEFAULT AS IDENTITY PRIMARY KEY"),
    (re.compile(r"\bINTEGER\b"), "BIGINT"),
    (re.compile(r"\bREAL\b"), "DOUBLE PRECISION"),
    (re.compile(r"\bBLOB\b"), "BYTEA"),
    # Byte order, as SQLite compares text: exports sort tracks, labels and ids alike on both backends
    # whatever the server's locale.
    (re.compile(r"\bTEXT\b"), 'TEXT COLLATE "C"'),
)

MIGRATION_LOCK = 0x6C746D656D00
"""pg_advisory_xact_lock key held while migrating, so that processes opening a new database at once take turns."""


def postgres_ddl(sql: str) -> str:
    """A migration's SQLite DDL in PostgreSQL's types (64-bit integers, doubles, bytea, byte-order text)."""
    for pattern, replacement in _PG_TYPES:
        sql = pattern.sub(replacement, sql)
    return sql


def migrate_postgres(conn: Any) -> None:
    """Bring a PostgreSQL database to SCHEMA_VERSION in one transaction (PostgreSQL's DDL is transactional),
    under an advisory lock. `conn` is an autocommit psycopg connection."""
    with conn.transaction():
        conn.execute("SELECT pg_advisory_xact_lock(%s)", (MIGRATION_LOCK,))
        conn.execute(postgres_ddl(CREATE_MIGRATIONS_TABLE))
        current = conn.execute("SELECT COALESCE(MAX(version), 0) FROM schema_migrations").fetchone()[0]
        for statements, row in pending(current):
            for statement in statements:
                conn.execute(postgres_ddl(statement))
            conn.execute(RECORD_MIGRATION.replace("?", "%s"), row)
