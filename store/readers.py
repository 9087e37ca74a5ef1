"""The store's readers: what the ingest's engine and the query side read, by column name, in SQL both backends
accept (`ltmem.store.sql`)."""

from __future__ import annotations

import json
from collections import defaultdict
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from pydantic import BaseModel

from ..config import Config, config_from_dict
from ..errors import NotFoundError, StoreError
from ..memory.calibration import CalibrationSamples
from ..memory.state import EnvironmentState, PendingSession, TrackState
from ..memory.vouching import vouches
from ..models import Decision, Event, EventType, Hypothesis, ObservationRecord, SessionRecord, Status, Vec3
from .sql import Backend, named, named_one, unblob, vec_from_json


class StoredTrack(BaseModel):
    """A track's stored row (Live and Meta memory), as the query side reads it: immutable, without the engine's
    working fields (appearance, support, pending sessions) that ltmem.memory.state.TrackState carries."""

    environment: str
    track_id: str
    label: str
    created_session: int
    v0: float
    volatility: float
    status: Status
    position: Vec3 | None
    last_seen_session: int | None
    move_count: int
    change_count: int
    hypotheses: list[Hypothesis]
    residuals_m: list[float] = []
    aliases: tuple[str, ...] = ()
    """Other labels it answers to (ltmem.memory.state.TrackState.aliases)."""


LIVE_COLUMNS = (
    "track_id, label, created_session, v0, volatility, status, position_json, last_seen_session,"
    " move_count, change_count, hypotheses_json, residuals_json, aliases_json"
)
"""The track columns that both the engine's state and the query side's records read."""


def live_fields(r: Mapping[str, Any]) -> dict[str, Any]:
    """A track's Live and Meta fields from a row holding `LIVE_COLUMNS`."""
    return {
        "track_id": r["track_id"],
        "label": r["label"],
        "created_session": r["created_session"],
        "v0": r["v0"],
        "volatility": r["volatility"],
        "status": Status(r["status"]),
        "position": vec_from_json(r["position_json"]),
        "last_seen_session": r["last_seen_session"],
        "move_count": r["move_count"],
        "change_count": r["change_count"],
        "hypotheses": [Hypothesis.model_validate(h) for h in json.loads(r["hypotheses_json"])],
        "residuals_m": [float(x) for x in json.loads(r["residuals_json"])],
        "aliases": tuple(str(x) for x in json.loads(r["aliases_json"])),
    }


class Readers(Backend):
    """Every read of a memory (see the module docstring)."""

    def environments(self) -> list[str]:
        return [r["name"] for r in named(self.conn.execute("SELECT name FROM environments ORDER BY name"))]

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
        """The engine's working state of `env` (empty for an environment the memory does not hold yet)."""
        row = named_one(
            self.conn.execute(
                "SELECT embedding_dim, last_session, last_applied_session, next_track_number"
                " FROM environments WHERE name = ?",
                (env,),
            )
        )
        state = EnvironmentState(env)
        if row is None:
            return state
        state.embedding_dim = row["embedding_dim"]
        state.last_session = row["last_session"]
        state.last_applied_session = row["last_applied_session"]
        state.next_track_number = row["next_track_number"]
        state.calibration = self.calibration_samples(env)
        state.label_similarities = self.label_similarities()
        state.unverified_sessions = self._unverified_sessions(env)
        for r in named(
            self.conn.execute(
                f"SELECT {LIVE_COLUMNS}, appearance, looks, support, pending_json"
                " FROM tracks WHERE environment = ? ORDER BY track_id",
                (env,),
            )
        ):
            live = live_fields(r)
            state.tracks[live["track_id"]] = TrackState(
                **live,
                appearance=unblob(r["appearance"]),
                looks=r["looks"],
                support=r["support"],
                pending=[
                    PendingSession(p["session"], p["observation_id"], tuple(p["position"]), p["supported"])  # type: ignore[arg-type]
                    for p in json.loads(r["pending_json"])
                ],
            )
        return state

    def _unverified_sessions(self, env: str) -> frozenset[int]:
        """Applied sessions after the first that do not vouch for their frame (EnvironmentState's field), by the
        configuration the environment was last ingested with."""
        rows = named(
            self.conn.execute(
                "SELECT idx, integrity_json FROM sessions WHERE environment = ? AND held = 0 ORDER BY idx", (env,)
            )
        )
        alignment = (self.config(env) or Config()).alignment
        return frozenset(
            int(r["idx"])
            for k, r in enumerate(rows)
            if k and r["integrity_json"] and not vouches(json.loads(r["integrity_json"]), alignment)
        )

    def config(self, env: str) -> Config | None:
        """The configuration the environment's last ingest ran with; None for a memory older than that record."""
        row = named_one(self.conn.execute("SELECT config_json FROM environments WHERE name = ?", (env,)))
        if row is None or row["config_json"] is None:
            return None
        try:
            return config_from_dict(json.loads(row["config_json"]))
        except (ValueError, TypeError) as exc:
            raise StoreError(
                f"{self.where}: environments.config_json of {env!r} is not a valid configuration: {exc}"
            ) from None

    def label_similarities(self) -> dict[tuple[str, str], float]:
        return {
            (r["a"], r["b"]): float(r["similarity"])
            for r in named(self.conn.execute("SELECT a, b, similarity FROM label_similarity"))
        }

    def session_digest(self, env: str, index: int) -> str | None:
        row = named_one(
            self.conn.execute("SELECT digest FROM sessions WHERE environment = ? AND idx = ?", (env, index))
        )
        return None if row is None else str(row["digest"])

    def observation_sources(self, env: str, ids: Sequence[str]) -> dict[str, tuple[int, str | None]]:
        """Which of `ids` the environment already holds: id -> (session index, source file). One pass over the
        environment's observations (the ids go in as one JSON array)."""
        rows = self.conn.execute(
            "SELECT o.observation_id, o.session, s.source FROM observations o JOIN sessions s"
            " ON s.environment = o.environment AND s.idx = o.session"
            f" WHERE o.environment = ? AND o.observation_id IN {self._id_list}",
            (env, self._id_list_arg(ids)),
        )
        return {r["observation_id"]: (int(r["session"]), r["source"]) for r in named(rows)}

    def stored_documents(self, env: str) -> list[tuple[dict[str, Any], str | None, dict[str, np.ndarray]]]:
        """Each ingested session's document, source and computed embeddings, in index order."""
        out = []
        for s in named(
            self.conn.execute(
                "SELECT idx, document_json, source FROM sessions WHERE environment = ? ORDER BY idx", (env,)
            )
        ):
            embs = {
                r["observation_id"]: arr
                for r in named(
                    self.conn.execute(
                        "SELECT observation_id, embedding FROM observations WHERE environment = ? AND session = ?"
                        " AND embedding IS NOT NULL",
                        (env, s["idx"]),
                    )
                )
                if (arr := unblob(r["embedding"])) is not None
            }
            out.append((json.loads(s["document_json"]), s["source"], embs))
        return out

    def index_status(self, env: str) -> tuple[int, int]:
        """(last ingested session, last session whose appearance vectors reached the vector index)."""
        row = named_one(
            self.conn.execute("SELECT last_session, indexed_session FROM environments WHERE name = ?", (env,))
        )
        return (0, 0) if row is None else (int(row["last_session"]), int(row["indexed_session"]))

    def indexed_vectors(self, env: str) -> dict[str, np.ndarray]:
        """What the vector index holds per track (as last recorded by `record_indexed`)."""
        return {
            r["track_id"]: arr
            for r in named(
                self.conn.execute("SELECT track_id, vector FROM indexed_vectors WHERE environment = ?", (env,))
            )
            if (arr := unblob(r["vector"])) is not None
        }

    def appearance_count(self, env: str) -> int:
        """How many tracks have an appearance vector (what the vector index should hold)."""
        row = named_one(
            self.conn.execute(
                "SELECT COUNT(*) AS n FROM tracks WHERE environment = ? AND appearance IS NOT NULL", (env,)
            )
        )
        return int(row["n"]) if row is not None else 0

    def appearances(self, env: str) -> list[tuple[str, str, np.ndarray]]:
        out = []
        for r in named(
            self.conn.execute(
                "SELECT track_id, label, appearance FROM tracks WHERE environment = ? AND appearance IS NOT NULL"
                " ORDER BY track_id",
                (env,),
            )
        ):
            arr = unblob(r["appearance"])
            if arr is not None:
                out.append((r["track_id"], r["label"], arr))
        return out

    def sessions(self, env: str) -> list[SessionRecord]:
        return [
            SessionRecord(
                environment=env,
                index=r["idx"],
                id=r["session_id"],
                recorded_at=r["recorded_at"],
                metadata=json.loads(r["metadata_json"]),
                held=bool(r["held"]),
                anchor_displacement_m=r["anchor_displacement_m"],
                anchors=r["anchors"],
                observations=r["n_observations"],
                matches=r["matches"],
                new_tracks=r["new_tracks"],
                holds=r["holds"],
                judge_calls=r["judge_calls"],
                tokens_prompt=r["tokens_prompt"],
                tokens_completion=r["tokens_completion"],
                integrity=None if r["integrity_json"] is None else json.loads(r["integrity_json"]),
                digest=r["digest"],
            )
            for r in named(
                self.conn.execute(
                    "SELECT idx, session_id, recorded_at, metadata_json, held, anchor_displacement_m, anchors,"
                    " n_observations, matches, new_tracks, holds, judge_calls, tokens_prompt, tokens_completion,"
                    " integrity_json, digest FROM sessions WHERE environment = ? ORDER BY idx",
                    (env,),
                )
            )
        ]

    def tracks(self, env: str) -> list[StoredTrack]:
        return [
            StoredTrack(environment=env, **live_fields(r))
            for r in named(
                self.conn.execute(f"SELECT {LIVE_COLUMNS} FROM tracks WHERE environment = ? ORDER BY track_id", (env,))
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
        return [
            Event(
                id=r["id"],
                environment=env,
                session=r["session"],
                track_id=r["track_id"],
                type=EventType(r["type"]),
                observation_id=r["observation_id"],
                position=vec_from_json(r["position_json"]),
                previous_position=vec_from_json(r["previous_position_json"]),
                displacement_m=r["displacement_m"],
                decided_session=r["decided_session"],
                details=json.loads(r["details_json"]),
            )
            for r in named(self.conn.execute(" ".join(sql), args))
        ]

    def event_counts(self, env: str) -> dict[str, int]:
        """Delta memory: events per type."""
        return {
            str(r["type"]): int(r["n"])
            for r in named(
                self.conn.execute(
                    "SELECT type, COUNT(*) AS n FROM events WHERE environment = ? GROUP BY type ORDER BY type", (env,)
                )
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
                session=r["session"],
                observation_id=r["observation_id"],
                label=r["label"],
                centroid=(r["x"], r["y"], r["z"]),
                track_id=r["track_id"],
                decision=Decision(r["decision"]),
                score=r["score"],
                evidence=json.loads(r["evidence_json"]),
                volume=r["volume"],
                confidence=r["confidence"],
            )
            for r in named(self.conn.execute(sql + " ORDER BY session, observation_id", args))
        ]

    def track_observations(self, env: str) -> tuple[dict[str, list[str]], dict[str, dict[str, None]]]:
        """Per track: its observation ids and the labels they carried (first sight first), in session order."""
        ids: dict[str, list[str]] = defaultdict(list)
        labels: dict[str, dict[str, None]] = defaultdict(dict)
        for r in named(
            self.conn.execute(
                "SELECT observation_id, track_id, label FROM observations WHERE environment = ?"
                " AND track_id IS NOT NULL ORDER BY session, observation_id",
                (env,),
            )
        ):
            ids[r["track_id"]].append(r["observation_id"])
            labels[r["track_id"]].setdefault(r["label"], None)
        return dict(ids), dict(labels)

    def volatility_history(self, env: str) -> dict[str, list[tuple[int, float]]]:
        out: dict[str, list[tuple[int, float]]] = defaultdict(list)
        for r in named(
            self.conn.execute(
                "SELECT track_id, session, value FROM volatility WHERE environment = ? ORDER BY track_id, session",
                (env,),
            )
        ):
            out[r["track_id"]].append((r["session"], r["value"]))
        return dict(out)

    def label_counts(self, env: str) -> dict[int, dict[str, int]]:
        out: dict[int, dict[str, int]] = defaultdict(dict)
        for r in named(
            self.conn.execute(
                "SELECT session, label, count FROM label_counts WHERE environment = ? ORDER BY session, label", (env,)
            )
        ):
            out[r["session"]][r["label"]] = r["count"]
        return dict(out)

    def _calibration_samples(self, env: str) -> Any:
        row = named_one(self.conn.execute("SELECT samples_json FROM calibration WHERE environment = ?", (env,)))
        return json.loads(row["samples_json"]) if row else None

    def calibration_samples(self, env: str) -> CalibrationSamples:
        """The environment's appearance calibration samples as of its last session (`fit()` and
        `fit_across_labels()` read them)."""
        return CalibrationSamples.from_json(self._calibration_samples(env))
