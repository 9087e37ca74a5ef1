"""The Tri-Memory store's SQL, shared by both backends: SQLite (the default, `ltmem.store.sqlite`) and PostgreSQL
(`ltmem.store.postgres`).

A backend supplies a connection with `execute(sql, args)` and `executemany(sql, rows)` (SQLite's `?` placeholders;
PostgreSQL's adapter translates them), `transaction(environment)`, `snapshot()` and `close()`. Everything the
ingest and the query side read or write is written once, here, in SQL that both dialects accept.
"""

from __future__ import annotations

import json
from collections import defaultdict
from collections.abc import Sequence
from contextlib import AbstractContextManager
from datetime import UTC, datetime
from typing import TYPE_CHECKING, Any, Protocol, Self

import numpy as np
from pydantic import BaseModel

from ltmem.config import Config, config_from_dict, config_to_dict
from ltmem.errors import NotFoundError, StoreError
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

if TYPE_CHECKING:  # the write side's engine pulls in scipy (~0.5 s); readers never need it
    from ltmem.memory.engine import SessionOutcome


class Connection(Protocol):
    """What the shared SQL needs of a backend's connection."""

    def execute(self, sql: str, args: Sequence[Any] = ..., /) -> Any: ...
    def executemany(self, sql: str, rows: Any, /) -> Any: ...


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


def _blob(arr: np.ndarray | None) -> bytes | None:
    return None if arr is None else np.asarray(arr, dtype=np.float32).tobytes()


def _unblob(data: bytes | None) -> np.ndarray | None:
    return None if data is None else np.frombuffer(data, dtype=np.float32).copy()



def _upsert(table: str, columns: Sequence[str], key: Sequence[str]) -> str:
    """INSERT that replaces the row with the same key: the one form SQLite and PostgreSQL both accept."""
    updates = ", ".join(f"{c} = excluded.{c}" for c in columns if c not in key)
    return (
        f"INSERT INTO {table} ({', '.join(columns)}) VALUES ({', '.join('?' * len(columns))})"
        f" ON CONFLICT ({', '.join(key)}) DO UPDATE SET {updates}"
    )


_TRACK_COLUMNS = (
    "environment", "track_id", "label", "created_session", "v0", "volatility", "status", "position_json",
    "last_seen_session", "appearance", "support", "move_count", "change_count", "hypotheses_json", "pending_json",
    "residuals_json",
)
UPSERT_TRACK = _upsert("tracks", _TRACK_COLUMNS, ("environment", "track_id"))
UPSERT_VOLATILITY = _upsert("volatility", ("environment", "track_id", "session", "value"),
                            ("environment", "track_id", "session"))
UPSERT_CALIBRATION = _upsert("calibration", ("environment", "samples_json"), ("environment",))
UPSERT_INDEXED = _upsert("indexed_vectors", ("environment", "track_id", "vector"), ("environment", "track_id"))

TABLES = (
    "environments", "sessions", "tracks", "observations", "events", "volatility", "label_counts",
    "indexed_vectors", "calibration", "label_similarity",
)
"""Every table of a memory (schema_migrations aside), parents first: what `ltmem migrate` copies."""


class SqlStore:
    """The store's read and write API over a backend's connection (see the module docstring)."""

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

    def environments(self) -> list[str]:
        return [r[0] for r in self.conn.execute("SELECT name FROM environments ORDER BY name")]

    _id_list = "(?)"
    """SQL for "one of the ids in the argument" (dialect-specific; `_id_list_arg` makes the argument)."""

    def _id_list_arg(self, ids: Sequence[str]) -> Any:
        raise NotImplementedError


    def resolve_environment(self, name: str | None) -> str:
        known = self.environments()
        if name is None:
            if len(known) == 1:
                return known[0]
            if not known:
                raise NotFoundError(f"the memory at {self.where} holds no environment yet")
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
                f"{self.where}: environments.config_json of {env!r} is not a valid configuration: {exc}"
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
            f" WHERE o.environment = ? AND o.observation_id IN {self._id_list}",
            (env, self._id_list_arg(ids)),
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
        conn: Connection,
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
        conn.execute(UPSERT_CALIBRATION, (env, _j(st.calibration.to_json())))
        conn.executemany(
            "INSERT INTO label_similarity VALUES (?, ?, ?) ON CONFLICT DO NOTHING",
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
            UPSERT_TRACK,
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
            UPSERT_VOLATILITY,
            [(env, tid, s, v) for tid, s, v in outcome.volatility],
        )
        conn.executemany(
            "INSERT INTO label_counts VALUES (?, ?, ?, ?)",
            [(env, rec.index, label, n) for label, n in sorted(outcome.label_counts.items())],
        )

    def delete_environment(self, conn: Connection, env: str) -> None:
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
        with self.transaction(env) as conn:
            self.write_indexed(conn, env, items, session, replace_all=replace_all)

    def write_indexed(
        self,
        conn: Connection,
        env: str,
        items: Sequence[tuple[str, str, np.ndarray]],
        session: int,
        *,
        replace_all: bool = False,
    ) -> None:
        """`record_indexed` inside the caller's transaction."""
        if replace_all:
            conn.execute("DELETE FROM indexed_vectors WHERE environment = ?", (env,))
        conn.executemany(UPSERT_INDEXED, [(env, tid, _blob(vec)) for tid, _, vec in items])
        conn.execute("UPDATE environments SET indexed_session = ? WHERE name = ?", (session, env))

    def appearance_count(self, env: str) -> int:
        """How many tracks have an appearance vector (what the vector index should hold)."""
        row = self.conn.execute(
            "SELECT COUNT(*) FROM tracks WHERE environment = ? AND appearance IS NOT NULL", (env,)
        ).fetchone()
        return int(row[0])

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
