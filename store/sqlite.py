"""The SQLite Tri-Memory store: the source of truth (Live, Delta, Meta and the observation history).

One file `ltmem.sqlite` in the memory folder, WAL mode so that readers never block the writer. A
session's outcome is written in one transaction (`apply`), so after a crash the memory holds a session
wholly or not at all.
"""

from __future__ import annotations

import json
import os
import sqlite3
from collections import defaultdict
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from datetime import UTC, datetime
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from pydantic import BaseModel

from ltmem.config import Config, config_from_dict, config_to_dict
from ltmem.errors import DamagedStoreError, NotFoundError, StoreError
from ltmem.memory.calibration import Calibration, CalibrationSamples
from ltmem.memory.state import EnvironmentState, PendingSession, TrackState
from ltmem.models import (
    EXPORT_SCHEMA,
    Decision,
    Event,
    EventType,
    Export,
    ExportEvent,
    ExportSession,
    ExportTrack,
    Hypothesis,
    ObservationRecord,
    SessionRecord,
    Status,
)
from ltmem.models import TrackState as TrackStateModel
from ltmem.store.schema import migrate

if TYPE_CHECKING:  # the write side's engine pulls in scipy (~0.5 s); readers never need it
    from ltmem.memory.engine import SessionOutcome

DB_NAME = "ltmem.sqlite"


class TrackRecord(BaseModel):
    """A track's Live and Meta memory, as queries read it."""

    environment: str
    track_id: str
    label: str
    created_session: int
    v0: float
    volatility: float
    status: Status
    position: tuple[float, float, float] | None
    last_seen_session: int | None
    move_count: int
    change_count: int
    hypotheses: list[Hypothesis]
    residuals_m: list[float] = []


def _j(value: Any) -> str:
    return json.dumps(value, separators=(",", ":"), ensure_ascii=False)


def _vec(text: str | None) -> tuple[float, float, float] | None:
    if text is None:
        return None
    v = json.loads(text)
    return None if v is None else (float(v[0]), float(v[1]), float(v[2]))


_LIVE_COLUMNS = (
    "track_id, label, created_session, v0, volatility, status, position_json, last_seen_session,"
    " move_count, change_count, hypotheses_json, residuals_json"
)
"""The track columns that both the engine's state and the query side's records read, in this order."""


def _live_fields(r: Sequence[Any]) -> dict[str, Any]:
    """A track's Live and Meta fields from a row that starts with `_LIVE_COLUMNS`."""
    return {
        "track_id": r[0],
        "label": r[1],
        "created_session": r[2],
        "v0": r[3],
        "volatility": r[4],
        "status": Status(r[5]),
        "position": _vec(r[6]),
        "last_seen_session": r[7],
        "move_count": r[8],
        "change_count": r[9],
        "hypotheses": [Hypothesis.model_validate(h) for h in json.loads(r[10])],
        "residuals_m": [float(x) for x in json.loads(r[11])],
    }


def is_damage(exc: BaseException) -> bool:
    """SQLite's corrupt-file errors (SQLITE_CORRUPT, SQLITE_NOTADB) are plain DatabaseErrors; its subclasses
    (locked, read-only, constraint) mean something else."""
    return type(exc) is sqlite3.DatabaseError


def damaged(path: Path, exc: BaseException) -> DamagedStoreError:
    """The one line a user sees for a damaged memory file, naming it as they gave it."""
    return DamagedStoreError(path, str(exc))


def _blob(arr: np.ndarray | None) -> bytes | None:
    return None if arr is None else np.asarray(arr, dtype=np.float32).tobytes()


def _unblob(data: bytes | None) -> np.ndarray | None:
    return None if data is None else np.frombuffer(data, dtype=np.float32).copy()


def _read_only_file_system(folder: Path) -> bool:
    try:
        return bool(os.statvfs(folder).f_flag & os.ST_RDONLY)
    except OSError:
        return False


def _read_only(folder: Path) -> bool:
    """The folder cannot be written: a read-only file system, or no write permission."""
    return _read_only_file_system(folder) or (folder.exists() and not os.access(folder, os.W_OK))


def _has_wal(path: Path) -> bool:
    wal = path.with_name(path.name + "-wal")
    return wal.exists() and wal.stat().st_size > 0


class SqliteStore:
    """Open (creating unless read_only) the memory in `memory_dir`.

    Read-only opening also works on a read-only file system (e.g. a memory mounted read-only) when the last
    writer closed cleanly."""

    def __init__(self, memory_dir: str | Path, *, read_only: bool = False, timeout_s: float = 60.0) -> None:
        self.memory_dir = Path(memory_dir)
        self.read_only = read_only
        self._sessions_memo: dict[str, tuple[int, list[SessionRecord]]] = {}
        path = self.db_path = self.memory_dir / DB_NAME
        if read_only and not path.exists():
            raise NotFoundError(f"no LT-Mem memory at {self.memory_dir} (expected {path}); run `ltmem ingest` first")
        try:
            if not read_only:
                self.memory_dir.mkdir(parents=True, exist_ok=True)
            uri = f"file:{path}?mode=ro" if read_only else f"file:{path}"
            self.conn = self._connect(uri, timeout_s)
            if not read_only:
                self.conn.execute("PRAGMA journal_mode = WAL")
                self.conn.execute("PRAGMA synchronous = FULL")
                migrate(self.conn)
            else:
                self.conn.execute("SELECT COUNT(*) FROM sqlite_master").fetchone()  # opens the WAL index now
        except sqlite3.OperationalError as exc:
            if not (read_only and _read_only_file_system(self.memory_dir) and not _has_wal(path)):
                why = " (the memory folder or its file system is read-only)" if _read_only(self.memory_dir) else ""
                raise StoreError(f"cannot open the memory at {path}{why}: {exc}") from None
            # A read-only file system: SQLite cannot create the WAL index (-shm) beside the file. With no
            # write-ahead log left, the file is the whole memory and nobody can change it: open it immutable.
            if getattr(self, "conn", None) is not None:
                self.conn.close()
            try:
                self.conn = self._connect(f"file:{path}?mode=ro&immutable=1", timeout_s)
                self.conn.execute("SELECT COUNT(*) FROM sqlite_master").fetchone()
            except sqlite3.OperationalError as exc2:
                raise StoreError(f"cannot open the memory at {path} (read-only): {exc2}") from None
        except sqlite3.DatabaseError as exc:  # not a database, or a damaged one (e.g. truncated)
            if getattr(self, "conn", None) is not None:
                self.conn.close()
            raise damaged(path, exc) from None
        except OSError as exc:  # creating the folder: permission denied, read-only file system, disk full
            raise StoreError(f"cannot open the memory at {path}: {exc.strerror}") from None

    @staticmethod
    def _connect(uri: str, timeout_s: float) -> sqlite3.Connection:
        conn = sqlite3.connect(uri, uri=True, timeout=timeout_s, isolation_level=None, check_same_thread=False)
        conn.execute(f"PRAGMA busy_timeout = {int(timeout_s * 1000)}")
        return conn

    def close(self) -> None:
        if not self.read_only:
            # Keep the planner's statistics fresh (cheap with an analysis limit: it samples), so that
            # per-track event queries use the per-track index rather than the log-order one.
            try:
                self.conn.execute("PRAGMA analysis_limit = 1000")
                self.conn.execute("ANALYZE")
            except sqlite3.Error:
                pass
        self.conn.close()

    def __enter__(self) -> SqliteStore:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @contextmanager
    def transaction(self) -> Iterator[sqlite3.Connection]:
        """BEGIN IMMEDIATE ... COMMIT; rolls back on any error, so nothing is half-written."""
        if self.read_only:
            raise StoreError("the memory was opened read-only")
        try:
            self.conn.execute("BEGIN IMMEDIATE")
        except sqlite3.OperationalError as exc:
            raise StoreError(f"cannot write the memory: {exc}") from None
        try:
            yield self.conn
            self.conn.execute("COMMIT")
        except BaseException as exc:
            if self.conn.in_transaction:  # a failed COMMIT (disk full, I/O error) may have rolled back already
                try:
                    self.conn.execute("ROLLBACK")
                except sqlite3.Error:
                    pass
            if is_damage(exc):
                raise damaged(self.db_path, exc) from None
            if isinstance(exc, sqlite3.OperationalError | sqlite3.DatabaseError):
                raise StoreError(f"cannot write the memory (nothing was changed): {exc}") from None
            raise

    @contextmanager
    def snapshot(self) -> Iterator[sqlite3.Connection]:
        """A read transaction: every query inside sees the same committed sessions."""
        self.conn.execute("BEGIN")
        try:
            yield self.conn
        finally:
            self.conn.execute("COMMIT")

    # -- environments ----------------------------------------------------------------------------

    def environments(self) -> list[str]:
        try:
            return [r[0] for r in self.conn.execute("SELECT name FROM environments ORDER BY name")]
        except sqlite3.OperationalError as exc:
            if "no such table" in str(exc):  # a file that was never migrated holds nothing
                return []
            raise StoreError(f"cannot read the memory at {self.memory_dir}: {exc}") from None

    def resolve_environment(self, name: str | None) -> str:
        known = self.environments()
        if name is None:
            if len(known) == 1:
                return known[0]
            if not known:
                raise NotFoundError(f"the memory at {self.memory_dir} holds no environment yet")
            raise NotFoundError(f"several environments ({', '.join(known)}): name one with --environment")
        if name not in known:
            have = ", ".join(known) if known else "none"
            raise NotFoundError(f"unknown environment {name!r}; the memory holds: {have}")
        return name

    def load_state(self, env: str) -> EnvironmentState:
        row = self.conn.execute(
            "SELECT embedding_dim, last_session, last_applied_session, next_track_number"
            " FROM environments WHERE name = ?",
            (env,),
        ).fetchone()
        state = EnvironmentState(env)
        if row is None:
            return state
        state.embedding_dim, state.last_session, state.last_applied_session, state.next_track_number = row
        cal = self.conn.execute("SELECT samples_json FROM calibration WHERE environment = ?", (env,)).fetchone()
        state.calibration = CalibrationSamples.from_json(json.loads(cal[0]) if cal else None)
        state.label_similarities = self.label_similarities()
        for r in self.conn.execute(
            f"SELECT {_LIVE_COLUMNS}, appearance, support, pending_json"
            " FROM tracks WHERE environment = ? ORDER BY track_id",
            (env,),
        ):
            live = _live_fields(r)
            state.tracks[live["track_id"]] = TrackState(
                **live,
                appearance=_unblob(r[12]),
                support=r[13],
                pending=[
                    PendingSession(p["session"], p["observation_id"], tuple(p["position"]), p["supported"])  # type: ignore[arg-type]
                    for p in json.loads(r[14])
                ],
            )
        return state

    def config(self, env: str) -> Config | None:
        """The configuration the environment's last ingest ran with; None for a memory older than that record."""
        row = self.conn.execute("SELECT config_json FROM environments WHERE name = ?", (env,)).fetchone()
        if row is None or row[0] is None:
            return None
        try:
            return config_from_dict(json.loads(row[0]))
        except (ValueError, TypeError) as exc:
            raise StoreError(
                f"{self.db_path}: environments.config_json of {env!r} is not a valid configuration: {exc}"
            ) from None

    def label_similarities(self) -> dict[tuple[str, str], float]:
        return {(a, b): float(v) for a, b, v in self.conn.execute("SELECT a, b, similarity FROM label_similarity")}

    def session_digest(self, env: str, index: int) -> str | None:
        row = self.conn.execute(
            "SELECT digest FROM sessions WHERE environment = ? AND idx = ?", (env, index)
        ).fetchone()
        return None if row is None else str(row[0])

    def observation_sources(self, env: str, ids: Sequence[str]) -> dict[str, tuple[int, str | None]]:
        """Which of `ids` the environment already holds: id -> (session index, source file). One pass over the
        environment's observations (the ids go in as one JSON array)."""
        rows = self.conn.execute(
            "SELECT o.observation_id, o.session, s.source FROM observations o JOIN sessions s"
            " ON s.environment = o.environment AND s.idx = o.session"
            " WHERE o.environment = ? AND o.observation_id IN (SELECT value FROM json_each(?))",
            (env, _j(list(ids))),
        )
        return {r[0]: (int(r[1]), r[2]) for r in rows}

    def stored_documents(self, env: str) -> list[tuple[dict[str, Any], str | None, dict[str, np.ndarray]]]:
        """Each ingested session's document, source and computed embeddings, in index order."""
        out = []
        for idx, doc, source in self.conn.execute(
            "SELECT idx, document_json, source FROM sessions WHERE environment = ? ORDER BY idx", (env,)
        ):
            embs = {
                oid: arr
                for oid, blob in self.conn.execute(
                    "SELECT observation_id, embedding FROM observations WHERE environment = ? AND session = ?"
                    " AND embedding IS NOT NULL",
                    (env, idx),
                )
                if (arr := _unblob(blob)) is not None
            }
            out.append((json.loads(doc), source, embs))
        return out

    # -- writing -----------------------------------------------------------------------------------

    def apply(
        self,
        conn: sqlite3.Connection,
        outcome: SessionOutcome,
        document: dict[str, Any],
        digest: str,
        source: str | None,
        computed_embeddings: dict[str, np.ndarray] | None = None,
        *,
        config: Config | None = None,
    ) -> None:
        """Write one session's outcome inside the caller's transaction (with the configuration it was decided
        with, when given; otherwise the environment keeps the one it has)."""
        st, rec = outcome.state, outcome.record
        env = st.environment
        conn.execute(
            "INSERT INTO environments"
            " (name, embedding_dim, last_session, last_applied_session, next_track_number, config_json)"
            " VALUES (?, ?, ?, ?, ?, ?) ON CONFLICT(name) DO UPDATE SET embedding_dim = excluded.embedding_dim,"
            " last_session = excluded.last_session, last_applied_session = excluded.last_applied_session,"
            " next_track_number = excluded.next_track_number,"
            " config_json = COALESCE(excluded.config_json, environments.config_json)",
            (
                env,
                st.embedding_dim,
                st.last_session,
                st.last_applied_session,
                st.next_track_number,
                None if config is None else json.dumps(config_to_dict(config), sort_keys=True),
            ),
        )
        conn.execute(
            "INSERT INTO sessions VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
            (
                env,
                rec.index,
                rec.id,
                rec.recorded_at,
                _j(rec.metadata),
                digest,
                _j(document),
                source,
                int(rec.held),
                rec.anchor_displacement_m,
                rec.anchors,
                rec.observations,
                rec.matches,
                rec.new_tracks,
                rec.holds,
                rec.judge_calls,
                rec.tokens_prompt,
                rec.tokens_completion,
                datetime.now(UTC).isoformat(timespec="seconds"),
                None if rec.integrity is None else _j(rec.integrity),
            ),
        )
        conn.execute("INSERT OR REPLACE INTO calibration VALUES (?, ?)", (env, _j(st.calibration.to_json())))
        conn.executemany(
            "INSERT OR IGNORE INTO label_similarity VALUES (?, ?, ?)",
            [(a, b, v) for (a, b), v in sorted(outcome.label_pairs.items())],
        )
        computed = computed_embeddings or {}
        conn.executemany(
            "INSERT INTO observations VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
            [
                (
                    env,
                    o.session,
                    o.observation_id,
                    o.label,
                    o.centroid[0],
                    o.centroid[1],
                    o.centroid[2],
                    o.track_id,
                    o.decision.value,
                    o.score,
                    _j(o.evidence),
                    o.volume,
                    o.confidence,
                    _blob(computed.get(o.observation_id)),
                )
                for o in outcome.observations
            ],
        )
        conn.executemany(
            "INSERT INTO events (environment, session, track_id, type, observation_id, position_json,"
            " previous_position_json, displacement_m, decided_session, details_json)"
            " VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
            [
                (
                    env,
                    e.session,
                    e.track_id,
                    e.type.value,
                    e.observation_id,
                    None if e.position is None else _j(e.position),
                    None if e.previous_position is None else _j(e.previous_position),
                    e.displacement_m,
                    e.decided_session,
                    _j(e.details),
                )
                for e in sorted(outcome.events, key=lambda e: (e.session, e.track_id or ""))
            ],
        )
        changed = [st.tracks[t] for t in sorted(outcome.changed_tracks) if t in st.tracks]
        conn.executemany(
            "INSERT OR REPLACE INTO tracks VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
            [
                (
                    env,
                    t.track_id,
                    t.label,
                    t.created_session,
                    t.v0,
                    t.volatility,
                    t.status.value,
                    None if t.position is None else _j(t.position),
                    t.last_seen_session,
                    _blob(t.appearance),
                    t.support,
                    t.move_count,
                    t.change_count,
                    _j([h.model_dump() for h in t.hypotheses]),
                    _j(
                        [
                            {
                                "session": p.session,
                                "observation_id": p.observation_id,
                                "position": p.position,
                                "supported": p.supported,
                            }
                            for p in t.pending
                        ]
                    ),
                    _j([round(x, 4) for x in t.residuals_m]),
                )
                for t in changed
            ],
        )
        conn.executemany(
            "INSERT OR REPLACE INTO volatility VALUES (?, ?, ?, ?)",
            [(env, tid, s, v) for tid, s, v in outcome.volatility],
        )
        conn.executemany(
            "INSERT INTO label_counts VALUES (?, ?, ?, ?)",
            [(env, rec.index, label, n) for label, n in sorted(outcome.label_counts.items())],
        )

    def delete_environment(self, conn: sqlite3.Connection, env: str) -> None:
        for table in (
            "sessions",
            "tracks",
            "observations",
            "events",
            "volatility",
            "label_counts",
            "indexed_vectors",
            "calibration",
        ):
            conn.execute(f"DELETE FROM {table} WHERE environment = ?", (env,))
        conn.execute("DELETE FROM environments WHERE name = ?", (env,))

    def index_status(self, env: str) -> tuple[int, int]:
        """(last ingested session, last session whose appearance vectors reached the vector index)."""
        row = self.conn.execute(
            "SELECT last_session, indexed_session FROM environments WHERE name = ?", (env,)
        ).fetchone()
        return (0, 0) if row is None else (int(row[0]), int(row[1]))

    def indexed_vectors(self, env: str) -> dict[str, np.ndarray]:
        """What the vector index holds per track (as last recorded by `record_indexed`)."""
        return {
            tid: arr
            for tid, blob in self.conn.execute(
                "SELECT track_id, vector FROM indexed_vectors WHERE environment = ?", (env,)
            )
            if (arr := _unblob(blob)) is not None
        }

    def record_indexed(
        self, env: str, items: Sequence[tuple[str, str, np.ndarray]], session: int, *, replace_all: bool = False
    ) -> None:
        """After the index accepted `items`: mirror them and mark the index current up to `session`."""
        with self.transaction() as conn:
            if replace_all:
                conn.execute("DELETE FROM indexed_vectors WHERE environment = ?", (env,))
            conn.executemany(
                "INSERT OR REPLACE INTO indexed_vectors VALUES (?, ?, ?)",
                [(env, tid, _blob(vec)) for tid, _, vec in items],
            )
            conn.execute("UPDATE environments SET indexed_session = ? WHERE name = ?", (session, env))

    def appearances(self, env: str) -> list[tuple[str, str, np.ndarray]]:
        out = []
        for tid, label, blob in self.conn.execute(
            "SELECT track_id, label, appearance FROM tracks WHERE environment = ? AND appearance IS NOT NULL"
            " ORDER BY track_id",
            (env,),
        ):
            arr = _unblob(blob)
            if arr is not None:
                out.append((tid, label, arr))
        return out

    # -- reading -----------------------------------------------------------------------------------

    def sessions(self, env: str) -> list[SessionRecord]:
        """The sessions of `env` in index order. A read-only store reuses its last read until another
        connection commits (SQLite's data_version): every query-side call checks them, and parsing each
        session's metadata again was most of a small tool call's own time."""
        if not self.read_only or self.conn.in_transaction:
            return self._read_sessions(env)
        version = self.conn.execute("PRAGMA data_version").fetchone()[0]
        hit = self._sessions_memo.get(env)
        if hit is None or hit[0] != version:
            hit = (version, self._read_sessions(env))
            self._sessions_memo[env] = hit
        return list(hit[1])

    def _read_sessions(self, env: str) -> list[SessionRecord]:
        return [
            SessionRecord(
                environment=env,
                index=r[0],
                id=r[1],
                recorded_at=r[2],
                metadata=json.loads(r[3]),
                held=bool(r[4]),
                anchor_displacement_m=r[5],
                anchors=r[6],
                observations=r[7],
                matches=r[8],
                new_tracks=r[9],
                holds=r[10],
                judge_calls=r[11],
                tokens_prompt=r[12],
                tokens_completion=r[13],
                integrity=None if r[14] is None else json.loads(r[14]),
                digest=r[15],
            )
            for r in self.conn.execute(
                "SELECT idx, session_id, recorded_at, metadata_json, held, anchor_displacement_m, anchors,"
                " n_observations, matches, new_tracks, holds, judge_calls, tokens_prompt, tokens_completion,"
                " integrity_json, digest FROM sessions WHERE environment = ? ORDER BY idx",
                (env,),
            )
        ]

    def tracks(self, env: str) -> list[TrackRecord]:
        return [
            TrackRecord(environment=env, **_live_fields(r))
            for r in self.conn.execute(
                f"SELECT {_LIVE_COLUMNS} FROM tracks WHERE environment = ? ORDER BY track_id", (env,)
            )
        ]

    def events(
        self,
        env: str,
        *,
        track_id: str | None = None,
        types: Sequence[EventType | str] | None = None,
        session_from: int | None = None,
        session_to: int | None = None,
        after_id: int | None = None,
        limit: int | None = None,
        newest_first: bool = False,
    ) -> list[Event]:
        """Delta memory in (session, track) order; `after_id` and `limit` page through it by event id
        (`newest_first`: in reverse, `after_id` then the id the page continues below)."""
        sql = [
            "SELECT id, session, track_id, type, observation_id, position_json, previous_position_json,"
            " displacement_m, decided_session, details_json FROM events WHERE environment = ?"
        ]
        args: list[Any] = [env]
        if track_id is not None:
            sql.append("AND track_id = ?")
            args.append(track_id)
        if types:
            sql.append(f"AND type IN ({','.join('?' * len(types))})")
            args.extend(str(EventType(t).value) for t in types)
        if session_from is not None:
            sql.append("AND session >= ?")
            args.append(session_from)
        if session_to is not None:
            sql.append("AND session <= ?")
            args.append(session_to)
        if after_id is not None:
            sql.append("AND id < ?" if newest_first else "AND id > ?")
            args.append(after_id)
        sql.append("ORDER BY id DESC" if newest_first else "ORDER BY id")
        if limit is not None:
            sql.append("LIMIT ?")
            args.append(limit)
        out = []
        for r in self.conn.execute(" ".join(sql), args):
            e = Event(
                id=r[0],
                environment=env,
                session=r[1],
                track_id=r[2],
                type=EventType(r[3]),
                observation_id=r[4],
                position=_vec(r[5]),
                previous_position=_vec(r[6]),
                displacement_m=r[7],
                decided_session=r[8],
                details=json.loads(r[9]),
            )
            out.append(e)
        return out

    def event_counts(self, env: str) -> dict[str, int]:
        """Delta memory: events per type."""
        return {
            str(t): int(n)
            for t, n in self.conn.execute(
                "SELECT type, COUNT(*) FROM events WHERE environment = ? GROUP BY type ORDER BY type", (env,)
            )
        }

    def observations(self, env: str, track_id: str | None = None) -> list[ObservationRecord]:
        sql = (
            "SELECT session, observation_id, label, x, y, z, track_id, decision, score, evidence_json, volume,"
            " confidence FROM observations WHERE environment = ?"
        )
        args: list[Any] = [env]
        if track_id is not None:
            sql += " AND track_id = ?"
            args.append(track_id)
        return [
            ObservationRecord(
                environment=env,
                session=r[0],
                observation_id=r[1],
                label=r[2],
                centroid=(r[3], r[4], r[5]),
                track_id=r[6],
                decision=Decision(r[7]),
                score=r[8],
                evidence=json.loads(r[9]),
                volume=r[10],
                confidence=r[11],
            )
            for r in self.conn.execute(sql + " ORDER BY session, observation_id", args)
        ]

    def volatility_history(self, env: str) -> dict[str, list[tuple[int, float]]]:
        out: dict[str, list[tuple[int, float]]] = defaultdict(list)
        for tid, s, v in self.conn.execute(
            "SELECT track_id, session, value FROM volatility WHERE environment = ? ORDER BY track_id, session", (env,)
        ):
            out[tid].append((s, v))
        return dict(out)

    def label_counts(self, env: str) -> dict[int, dict[str, int]]:
        out: dict[int, dict[str, int]] = defaultdict(dict)
        for s, label, n in self.conn.execute(
            "SELECT session, label, count FROM label_counts WHERE environment = ? ORDER BY session, label", (env,)
        ):
            out[s][label] = n
        return dict(out)

    # -- export ------------------------------------------------------------------------------------

    def export(self, env: str | None = None) -> Export:
        """The whole memory (or one environment) as one `ltmem.export/v1` document."""
        envs = [self.resolve_environment(env)] if env is not None else self.environments()
        sessions: list[ExportSession] = []
        tracks: list[ExportTrack] = []
        events: list[ExportEvent] = []
        calibration: list[dict[str, Any]] = []
        configs: list[dict[str, Any]] = []
        with self.snapshot():
            for e in envs:
                sessions += [
                    ExportSession(
                        environment=e,
                        index=s.index,
                        id=s.id,
                        recorded_at=s.recorded_at,
                        held=s.held,
                        integrity=s.integrity,
                    )
                    for s in self.sessions(e)
                ]
                obs_by_track: dict[str, list[str]] = defaultdict(list)
                labels_by_track: dict[str, dict[str, None]] = defaultdict(dict)
                for oid, tid, label in self.conn.execute(
                    "SELECT observation_id, track_id, label FROM observations WHERE environment = ?"
                    " AND track_id IS NOT NULL ORDER BY session, observation_id",
                    (e,),
                ):
                    obs_by_track[tid].append(oid)
                    labels_by_track[tid].setdefault(label, None)
                for t in self.tracks(e):
                    tracks.append(
                        ExportTrack(
                            environment=e,
                            track_id=t.track_id,
                            label=t.label,
                            label_variants=[lab for lab in labels_by_track.get(t.track_id, {}) if lab != t.label],
                            observation_ids=obs_by_track.get(t.track_id, []),
                            volatility=round(t.volatility, 6),
                            move_count=t.move_count,
                            change_count=t.change_count,
                            state=TrackStateModel(
                                status=t.status,
                                position=t.position,
                                last_seen_session=t.last_seen_session,
                                hypotheses=t.hypotheses,
                            ),
                        )
                    )
                for ev in sorted(self.events(e), key=lambda x: (x.session, x.track_id or "", x.id or 0)):
                    events.append(
                        ExportEvent(
                            environment=e,
                            track_id=ev.track_id,
                            session=ev.session,
                            type=ev.type,
                            observation_id=ev.observation_id,
                            position=ev.position,
                            previous_position=ev.previous_position,
                            displacement_m=ev.displacement_m,
                        )
                    )
                calibration.append({"environment": e, "appearance": self.calibration(e).summary()})
                built_with = self.config(e)
                configs.append({"environment": e, "config": None if built_with is None else config_to_dict(built_with)})
        return Export(
            schema=EXPORT_SCHEMA,
            sessions=sessions,
            tracks=tracks,
            events=events,
            calibration=calibration,
            configs=configs,
        )

    def calibration(self, env: str) -> Calibration:
        """The environment's appearance calibration as of its last session."""
        row = self.conn.execute("SELECT samples_json FROM calibration WHERE environment = ?", (env,)).fetchone()
        return CalibrationSamples.from_json(json.loads(row[0]) if row else None).fit()
